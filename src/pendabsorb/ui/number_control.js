// NumberControl (widgets.py): a labelled slider and a number box in one Bokeh model.
//
// The slider moves the box's number while dragging and commits on release (or on each arrow
// key); the box commits on Enter or when it loses focus.  Only a commit sets `model.value`,
// so the server hears one change per user decision, never the drag in between.  Box and slider
// share one range, [start, end], shown under the slider: a typed number outside it is refused
// in the control (named, with the range) and never sent, so box and slider keep the old value.

export function render({ model, el }) {
  const uid = Math.random().toString(36).slice(2)
  const top = document.createElement("div")
  top.className = "top"
  const label = document.createElement("label")
  label.className = "label"
  label.htmlFor = `box-${uid}`
  const tip = document.createElement("span")
  tip.className = "tip"
  tip.textContent = "?"
  tip.tabIndex = 0
  const box = document.createElement("input")
  Object.assign(box, { type: "text", id: `box-${uid}`, className: "box", inputMode: "decimal",
                       spellcheck: false, autocomplete: "off" })
  const range = document.createElement("input")
  Object.assign(range, { type: "range", className: "range" })
  const ends = document.createElement("div")
  ends.className = "ends"
  const lo = document.createElement("span")
  const hi = document.createElement("span")
  ends.append(lo, hi)
  const note = document.createElement("div")
  note.className = "note"
  note.setAttribute("role", "alert")
  top.append(label, tip, box)
  el.append(top, range, ends, note)

  const fmt = (v) => {
    if (v === null || v === undefined || !Number.isFinite(v)) return String(v)
    return model.integer ? String(Math.round(v)) : String(Number(v.toPrecision(6)))
  }
  const texts = () => {
    label.textContent = model.label
    tip.title = model.description
    tip.setAttribute("aria-label", model.description)
    range.setAttribute("aria-label", model.label)
  }
  const show = () => {
    range.min = model.start
    range.max = model.end
    range.step = model.step
    range.value = model.value
    lo.textContent = fmt(model.start)
    hi.textContent = fmt(model.end)
    box.title = `allowed: ${fmt(model.start)} to ${fmt(model.end)}`
    box.value = fmt(model.value)
    box.classList.remove("bad")
    note.textContent = ""
  }
  const commit = (v) => {
    if (v === model.value) show()  // nothing changes: just tidy the box (e.g. "0.10" -> "0.1")
    else model.value = v           // the server's answer comes back through model.on("value")
  }
  const typed = () => {
    const text = box.value.trim()
    // the box shows 6 significant digits of a value held to 12: the text it shows, typed back or
    // left as it is, means "keep the value", not "round it to what is shown"
    if (text === fmt(model.value)) { show(); return }
    const v = Number(text.replace(/^([+-]?\d*),(\d+)$/, "$1.$2"))  // a decimal comma too: "0,12"
    const kind = model.integer ? "whole number" : "number"
    const refuse = (why) => {
      box.classList.add("bad")
      note.textContent = `${model.label}: ${why}; the value stays ${fmt(model.value)} (Esc restores it)`
    }
    if (text === "" || !Number.isFinite(v) || (model.integer && !Number.isInteger(v))) {
      refuse(`"${text}" is not a ${kind}`)
      return
    }
    if (v < model.start || v > model.end) {
      refuse(`${text} is outside the allowed range, a ${kind} from ${fmt(model.start)} to ${fmt(model.end)}`)
      return
    }
    commit(v)
  }
  range.addEventListener("input", () => { box.value = fmt(Number(range.value)) })
  range.addEventListener("change", () => commit(Number(range.value)))
  box.addEventListener("keydown", (e) => {
    if (e.key === "Enter") typed()
    else if (e.key === "Escape") show()
  })
  box.addEventListener("change", typed)  // focus left the box with an edited value
  model.on(["value", "start", "end", "step"], show)
  model.on(["label", "description"], texts)
  texts()
  show()
}
