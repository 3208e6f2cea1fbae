# One image for every co-simulation service: the zenoh router (a Python session in router
# mode), the component nodes (`cosim node`) and the master (`cosim run --distributed`).
# The FMUs are pythonfmu FMUs: they run on the Python of the process that loads them, which
# has the project installed here.
FROM python:3.11-slim

ENV PIP_NO_CACHE_DIR=1 PYTHONUNBUFFERED=1 MPLBACKEND=Agg
WORKDIR /app

COPY pyproject.toml README.m[d] ./
COPY cosim ./cosim
COPY fmus ./fmus
COPY flightstack ./flightstack
RUN pip install . && cosim fmus build --out /app/build/fmus

# every service joins the compose network's router as a zenoh client (see docker-compose.yml)
ENV COSIM_ZENOH_MODE=client

CMD ["cosim", "run", "--help"]
