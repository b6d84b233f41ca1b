# The paper's test (El Centro 1940 NS x 0.2 with AMD control) in containers: a Zenoh router,
# the recorder, the actuator and table slaves (daemons that stay up between tests) and a
# master that runs one test and exits.
#   docker compose up --build                 # runs the test; the daemons stay up (Ctrl-C)
#   docker compose run --rm master            # the next test against the same daemons
#   docker compose down
# Records other than El Centro: RTHS_RECORDS_DIR=/path/to/records (mounted read-only).
# Shorter test: RTHS_DURATION_S=10 (every service: the value is part of the config hash).
# Files: ./runs/compose/<run id>.mcap (+ .stats.json), ./runs/compose/summary.json, figures.
# Every node is a Zenoh client of the router (examples/deploy/elcentro20_amd_router.toml:
# the default realtime safety settings). Every link is mutual TLS
# with the access control on the router: the one-shot `certs` service makes a lab CA and the
# certificates of master, actuator, table, recorder and router in the named volume `certs`
# (kept between runs; `docker compose down -v` drops it), mounted read-only everywhere else.
# tests/test_compose.py runs every command below natively, so this file cannot rot.
x-node: &node
  build: .
  image: rths:latest
  volumes:
    - ./runs:/app/runs
    - ${RTHS_RECORDS_DIR:-./records}:/app/records:ro
    - certs:/app/certs:ro
  environment:
    RTHS_RECORDS: /app/records
  init: true              # SIGTERM reaches rths: the slaves ramp to safe, the files close
  stop_grace_period: 15s

services:
  certs:
    build: .
    image: rths:latest
    volumes:
      - certs:/app/certs
    restart: "no"
    command: [certs, init, certs, --nodes, "master,actuator,table,recorder,router",
              --host, router=router, --exist-ok]

  router:
    <<: *node
    depends_on: {certs: {condition: service_completed_successfully}}
    command: [router, --listen, tcp/0.0.0.0:7447, --tls-dir, certs]
    healthcheck:
      test: [CMD, python, -c, "import socket; socket.create_connection(('127.0.0.1', 7447), 2)"]
      interval: 2s
      timeout: 3s
      retries: 15

  recorder:
    <<: *node
    depends_on: {router: {condition: service_healthy}}
    command: [node, recorder, examples/deploy/elcentro20_amd_router.toml,
              --set, 'network.connect=["tcp/router:7447"]', --set, 'network.security.tls_dir="certs"',
              --set, "run.duration_s=${RTHS_DURATION_S:-0}",
              --out-dir, runs/compose, --log-format, json]
    healthcheck: &health
      test: [CMD, rths, status, recorder, examples/deploy/elcentro20_amd_router.toml,
             --set, 'network.connect=["tcp/router:7447"]', --set, 'network.security.tls_dir="certs"']
      interval: 2s
      timeout: 5s
      retries: 15

  actuator:
    <<: *node
    depends_on: {router: {condition: service_healthy}}
    command: [node, actuator, examples/deploy/elcentro20_amd_router.toml,
              --set, 'network.connect=["tcp/router:7447"]', --set, 'network.security.tls_dir="certs"',
              --set, "run.duration_s=${RTHS_DURATION_S:-0}",
              --log-format, json]
    healthcheck:
      <<: *health
      test: [CMD, rths, status, actuator, examples/deploy/elcentro20_amd_router.toml,
             --set, 'network.connect=["tcp/router:7447"]', --set, 'network.security.tls_dir="certs"']

  table:
    <<: *node
    depends_on: {router: {condition: service_healthy}}
    command: [node, table, examples/deploy/elcentro20_amd_router.toml,
              --set, 'network.connect=["tcp/router:7447"]', --set, 'network.security.tls_dir="certs"',
              --set, "run.duration_s=${RTHS_DURATION_S:-0}",
              --log-format, json]
    healthcheck:
      <<: *health
      test: [CMD, rths, status, table, examples/deploy/elcentro20_amd_router.toml,
             --set, 'network.connect=["tcp/router:7447"]', --set, 'network.security.tls_dir="certs"']

  master:
    <<: *node
    depends_on:
      recorder: {condition: service_healthy}
      actuator: {condition: service_healthy}
      table: {condition: service_healthy}
    restart: "no"
    command: [master, examples/deploy/elcentro20_amd_router.toml,
              --set, 'network.connect=["tcp/router:7447"]', --set, 'network.security.tls_dir="certs"',
              --set, "run.duration_s=${RTHS_DURATION_S:-0}",
              --pace, realtime, --summary, runs/compose/summary.json]

volumes:
  certs:
