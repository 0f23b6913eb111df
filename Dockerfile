# The README's main job in a container; its runs go to the /runs volume.
#   CPU (default):  docker build -t trl-torchrl .
#   CUDA learner:   docker build --build-arg TORCH_VARIANT=cu128 -t trl-torchrl:cuda .
#   main job:       docker run --rm -v "$PWD/runs:/runs" trl-torchrl          (CUDA image: add --gpus all)
#   other runs:     docker run --rm -v "$PWD/runs:/runs" trl-torchrl python -m trl_torchrl.train task=straight runs_dir=/runs
# tests/test_docker.py keeps the install and run steps equal to the README's commands.
FROM python:3.11-slim

# Which build of PyTorch's wheel index: cpu, or a CUDA one (cu126, cu128, ...) that brings its own CUDA runtime;
# the host then needs only the NVIDIA driver and `docker run --gpus all`, and device=auto trains on the GPU.
ARG TORCH_VARIANT=cpu
ENV PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

RUN useradd --create-home --uid 1000 trl && mkdir /runs && chown trl /runs

# torch first, in a layer of its own: the largest, and it changes least.
RUN pip install --index-url "https://download.pytorch.org/whl/${TORCH_VARIANT}" torch==2.13.0

WORKDIR /opt/trl-torchrl
COPY pyproject.toml README.md ./
COPY conf ./conf
COPY trl_torchrl ./trl_torchrl
# A regular install (the README's is editable, for a checkout): the Hydra configs ship inside the package.
RUN pip install .

# trl, by number: a host resolves it without the image's /etc/passwd.
USER 1000:1000
WORKDIR /home/trl
VOLUME /runs
CMD ["python", "-m", "trl_torchrl.train", "task=left", "algo=dueling", "runs_dir=/runs"]
