# octofarm on one Docker host: a master and any number of workers.
#
#   docker/build-images.sh                      # octofarm-master and octofarm-worker, no registry needed
#   docker-compose up -d --scale worker=3       # or: docker compose up -d --scale worker=3
#   target/release/octofarm submit scenes/spd/balls-3.nff --wait -o balls-3.png
#   docker-compose down                         # add -v to delete the master's images too
#
# Settings come from the environment of whoever runs compose (or a .env file here):
#
#   variable                 default            meaning
#   OCTOFARM_PUBLISH         127.0.0.1:50051    host address:port for the master's gRPC port
#                                               ("127.0.0.1:" = any free port; 0.0.0.0:50051 = every
#                                               interface, to take workers from other hosts)
#   OCTOFARM_ROWS_PER_TASK   1                  master: scanlines per task (serve --rows-per-task)
#   OCTOFARM_LEASE_TIMEOUT   10                 master: seconds without a heartbeat before a lease
#                                               expires (serve --lease-timeout)
#   OCTOFARM_THREADS         0                  worker: render threads, 0 = every core (--threads)
#   OCTOFARM_NAME            (container host    worker: name in job summaries (--name); leave unset
#                            name)              when scaling, or every worker gets the same name
#   OCTOFARM_IMAGE_TAG       latest             which images (docker/build-images.sh --tag)
#
# Workers reach the master as http://master:50051 on the project's private network.

services:
  master:
    image: octofarm-master:${OCTOFARM_IMAGE_TAG:-latest}
    command:
      - serve
      - --listen=0.0.0.0:50051
      - --data-dir=/data
      - --rows-per-task=${OCTOFARM_ROWS_PER_TASK:-1}
      - --lease-timeout=${OCTOFARM_LEASE_TIMEOUT:-10}
    ports:
      # Loopback only unless OCTOFARM_PUBLISH says otherwise.
      - "${OCTOFARM_PUBLISH:-127.0.0.1:50051}:50051"
    volumes:
      - master-data:/data
    healthcheck:
      # No shell in the image: the binary asks the gRPC health service itself.
      test: ["CMD", "/usr/local/bin/octofarm", "health", "--master", "http://127.0.0.1:50051", "--timeout", "3"]
      interval: 3s
      timeout: 5s
      retries: 3
      start_period: 2s
    stop_grace_period: 10s
    restart: unless-stopped

  worker:
    image: octofarm-worker:${OCTOFARM_IMAGE_TAG:-latest}
    depends_on:
      master:
        condition: service_healthy
    environment:
      OCTOFARM_MASTER: http://master:50051
      OCTOFARM_THREADS: ${OCTOFARM_THREADS:-0}
      # Passed through only when set on the host; unset = the container's host name.
      OCTOFARM_NAME:
      # Not used yet (authentication is still to come); pass it through when it is:
      # OCTOFARM_TOKEN: ${OCTOFARM_TOKEN}
    stop_grace_period: 10s
    restart: unless-stopped

volumes:
  master-data:
