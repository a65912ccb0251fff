# The lab server plus a Dask cluster for the sweep feature (one scheduler, two workers).
#   docker compose up --build        then open http://localhost:5006
# Workers run the same image, so they import the same pinned pendabsorb and numba cache.
name: pendabsorb

x-image: &image
  build: .
  image: pendabsorb:latest
  init: true            # reap zombies and forward signals to the server
  cap_drop: [ALL]
  security_opt: ["no-new-privileges:true"]
  restart: unless-stopped
  stop_grace_period: 30s  # workers close their sessions and helper processes before exiting (<= 25 s)

services:
  lab:
    <<: *image
    ports:
      - "127.0.0.1:5006:5006"   # loopback on the host: put a TLS reverse proxy in front (docs/class-server.md)
    environment:
      PENDABSORB_ALLOW_WEBSOCKET_ORIGIN: "localhost:5006,127.0.0.1:5006"
      PENDABSORB_NUM_PROCS: "2"
      PENDABSORB_MAX_SESSIONS: "40"
      PENDABSORB_DASK_SCHEDULER: "tcp://scheduler:8786"
      PENDABSORB_MAX_T_END: "5000"
      PENDABSORB_MAX_POINTS: "200000"
      PENDABSORB_COMPUTE_BUDGET_S: "30"
    depends_on: [scheduler]
    healthcheck:        # ready = a page can be built and the kernels load (docker/healthcheck.py, /readiness)
      test: ["CMD", "python", "/opt/pendabsorb/docker/healthcheck.py"]
      interval: 30s
      timeout: 30s
      start_period: 30s
      retries: 3
    mem_limit: 4g
    pids_limit: 256

  scheduler:
    <<: *image
    command: ["dask", "scheduler", "--host", "0.0.0.0", "--port", "8786", "--no-dashboard"]
    healthcheck:
      test: ["CMD", "python", "-c", "import socket; socket.create_connection(('127.0.0.1', 8786), 3)"]
      interval: 30s
      timeout: 5s
    mem_limit: 1g

  worker:
    <<: *image
    command: ["dask", "worker", "tcp://scheduler:8786", "--nworkers", "1", "--nthreads", "1",
              "--memory-limit", "1.5GiB", "--no-dashboard"]
    healthcheck:
      disable: true
    depends_on: [scheduler]
    deploy:
      replicas: 2
    mem_limit: 2g
