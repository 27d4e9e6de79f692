# The image services/kubernetes/leader-elect.yaml runs: the package from this repository, as the README's
# first command installs it. Build from the repository's root:
#   docker build -f services/kubernetes/Dockerfile -t leader-elect:0.1.0 .
FROM python:3.11-slim
COPY . /src
RUN pip install --no-cache-dir /src && rm -rf /src
USER 10001
ENTRYPOINT ["leader-elect"]
