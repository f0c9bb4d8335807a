# mavkin, installed the way the README does (pip from the source tree).
FROM python:3.11-slim
WORKDIR /src
COPY pyproject.toml README.md ./
COPY service ./service
COPY kinematics ./kinematics
COPY web ./web
RUN pip install --no-cache-dir . && useradd --create-home mavkin
USER mavkin
WORKDIR /home/mavkin
ENTRYPOINT ["mavkin"]
CMD ["run", "--help"]
