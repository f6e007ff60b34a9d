"""Generates the ``graspd.v1`` Python stubs from the repository's ``proto/`` folder: the
messages (``*_pb2.py`` with their ``*_pb2.pyi``), the gRPC stubs (``*_pb2_grpc.py``) and typed
signatures for those (``*_pb2_grpc.pyi``, by mypy-protobuf's ``protoc-gen-mypy_grpc``), so a
stub's ``PlanGrasps`` is known to take a ``PlanGraspsRequest`` and answer a
``PlanGraspsResponse``.

``make proto`` runs ``python -m graspd.protogen``; a test regenerates into a temporary folder and
fails when the committed stubs differ from what the proto files give.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
SRC_DIR = PACKAGE_DIR.parent
REPO_ROOT = SRC_DIR.parent.parent
PROTO_ROOT = REPO_ROOT / "proto"
GENERATED_SUFFIXES = ("_pb2.py", "_pb2.pyi", "_pb2_grpc.py", "_pb2_grpc.pyi")
GRPC_STUB_PLUGIN = "protoc-gen-mypy_grpc"


def grpc_stub_plugin() -> Path:
    """The ``protoc-gen-mypy_grpc`` executable: beside this Python's, else on ``PATH``."""
    beside = Path(sys.executable).parent / GRPC_STUB_PLUGIN
    if beside.exists():
        return beside
    found = shutil.which(GRPC_STUB_PLUGIN)
    if found is None:
        raise RuntimeError(f"{GRPC_STUB_PLUGIN} not found: install mypy-protobuf "
                           "(client-py/requirements.txt)")
    return Path(found)


def proto_files(proto_root: Path = PROTO_ROOT) -> list[Path]:
    """The ``.proto`` files of ``graspd.v1``, sorted."""
    return sorted((proto_root / "graspd" / "v1").glob("*.proto"))


def generate(out_dir: Path, proto_root: Path = PROTO_ROOT) -> list[Path]:
    """Writes the stubs under ``out_dir/graspd/v1`` and returns the files written."""
    from grpc_tools import protoc  # build-time dependency (grpcio-tools)

    out_dir.mkdir(parents=True, exist_ok=True)
    files = [str(path.relative_to(proto_root)) for path in proto_files(proto_root)]
    include = Path(protoc.__file__).resolve().parent / "_proto"
    args = [
        "protoc",
        f"-I{proto_root}",
        f"-I{include}",
        f"--python_out={out_dir}",
        f"--pyi_out={out_dir}",
        f"--grpc_python_out={out_dir}",
        f"--plugin={GRPC_STUB_PLUGIN}={grpc_stub_plugin()}",
        f"--mypy_grpc_out=only_sync,quiet:{out_dir}",
        *files,
    ]
    if protoc.main(args) != 0:
        raise RuntimeError(f"protoc failed on {files}")
    return sorted(
        path
        for path in (out_dir / "graspd" / "v1").iterdir()
        if path.name.endswith(GENERATED_SUFFIXES)
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=SRC_DIR, help="folder holding graspd/v1/")
    args = parser.parse_args(argv)
    for path in generate(args.out):
        sys.stdout.write(f"generated {path}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
