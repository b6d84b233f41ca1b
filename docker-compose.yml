# Local emulation with one container per node (the same processes `rths run` starts).
#   docker compose up --build        (needs a Docker engine)
# Each node listens on its own endpoint and connects to the others (Zenoh peer mode,
# multicast scouting off); all use the same config and run id, so the handshake matches.
x-node: &node
  build: .
  image: rths:latest
  volumes:
    - ./runs:/app/runs
  environment:
    RTHS_RECORDS: /app/records
services:
  recorder:
    <<: *node
    command: [node, recorder, examples/paper/elcentro20_amd.toml, --run-id, compose,
              --out, runs/compose/recording.mcap, --stats, runs/compose/recorder_stats.json,
              --set, 'network.endpoints={master="tcp/master:7447", actuator="tcp/actuator:7448", table="tcp/table:7449", recorder="tcp/0.0.0.0:7450"}']
  actuator:
    <<: *node
    command: [node, actuator, examples/paper/elcentro20_amd.toml, --run-id, compose,
              --set, 'network.endpoints={master="tcp/master:7447", actuator="tcp/0.0.0.0:7448", table="tcp/table:7449", recorder="tcp/recorder:7450"}']
  table:
    <<: *node
    command: [node, table, examples/paper/elcentro20_amd.toml, --run-id, compose,
              --set, 'network.endpoints={master="tcp/master:7447", actuator="tcp/actuator:7448", table="tcp/0.0.0.0:7449", recorder="tcp/recorder:7450"}']
  master:
    <<: *node
    depends_on: [recorder, actuator, table]
    command: [node, master, examples/paper/elcentro20_amd.toml, --run-id, compose,
              --pace, realtime, --summary, runs/compose/summary.json,
              --set, 'network.endpoints={master="tcp/0.0.0.0:7447", actuator="tcp/actuator:7448", table="tcp/table:7449", recorder="tcp/recorder:7450"}']
