# One image for every rths node; docker-compose.yml starts one container per node.
FROM python:3.11-slim
WORKDIR /app
COPY pyproject.toml setup.py README.md LICENSE ./
COPY rths rths
COPY rths_core rths_core
COPY rths_slave rths_slave
COPY protocol protocol
COPY rths_master rths_master
COPY rths_slave_actuator rths_slave_actuator
COPY rths_slave_table rths_slave_table
COPY plant_emulators plant_emulators
COPY recordings recordings
COPY examples examples
RUN pip install --no-cache-dir .
ENTRYPOINT ["rths"]
