"""Writes the tiny TorchScript modules the server's tests load (``affine.pt``) into a models
folder with their manifests (default ``target/testdata``, outside the tracked tree), and into its
``grasp_models/`` a grasp-quality model with known outputs beside models the server must refuse:
one that answers NaN, one that throws on forward, a corrupt file, a missing file, and a manifest
of another feature layout.

Run with the project's venv: ``.venv/bin/python models/testdata/make_testdata.py [OUT_DIR]``
(``make test`` does).
"""

import shutil
import sys
from pathlib import Path

import torch


class Affine(torch.nn.Module):
    """y = x Wᵀ + b, with tanh on the second output: known numbers for a smoke test."""

    def __init__(self) -> None:
        super().__init__()
        self.linear = torch.nn.Linear(3, 2)
        with torch.no_grad():
            self.linear.weight.copy_(torch.tensor([[1.0, 2.0, 3.0], [-1.0, 0.0, 1.0]]))
            self.linear.bias.copy_(torch.tensor([0.5, -0.5]))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.linear(x)
        return torch.stack([y[:, 0], torch.tanh(y[:, 1])], dim=1)


FEATURE_SPEC = "graspd-grasp-features/1"
FEATURE_LEN = 2608
"""The server's feature layout (``graspd_grasp::features``): 3 x 12 x 12 x 6 crop cells, then
16 scalars; index 2592 is width / largest opening."""


class WidthLogistic(torch.nn.Module):
    """P = sigmoid(4 * (0.5 - width / largest opening)): prefers narrow grasps, known numbers."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(4.0 * (0.5 - x[:, 2592:2593]))


class Nan(torch.nn.Module):
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x[:, :1] * float("nan")


class Throws(torch.nn.Module):
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[1] > 0:
            raise RuntimeError("this model always fails")
        return x


def _grasp_manifest(name: str, file: str, spec: str = FEATURE_SPEC) -> str:
    return (f'name = "{name}"\nkind = "grasp_quality"\nfile = "{file}"\n'
            f'input_dim = {FEATURE_LEN}\noutput_dim = 1\nfeature_spec = "{spec}"\n'
            f'description = "test model"\n')


def write_grasp_models(out_dir: Path) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    torch.jit.script(WidthLogistic()).save(str(out_dir / "width_logistic.pt"))
    (out_dir / "width_logistic.toml").write_text(
        _grasp_manifest("width_logistic", "width_logistic.pt"))
    torch.jit.script(Nan()).save(str(out_dir / "nan.pt"))
    (out_dir / "nan.toml").write_text(_grasp_manifest("nan", "nan.pt"))
    torch.jit.script(Throws()).save(str(out_dir / "throws.pt"))
    (out_dir / "throws.toml").write_text(_grasp_manifest("throws", "throws.pt"))
    (out_dir / "corrupt.pt").write_bytes(b"PK\x03\x04 this is not a TorchScript archive")
    (out_dir / "corrupt.toml").write_text(_grasp_manifest("corrupt", "corrupt.pt"))
    (out_dir / "missing.toml").write_text(_grasp_manifest("missing", "missing.pt"))
    (out_dir / "old_spec.toml").write_text(
        _grasp_manifest("old_spec", "width_logistic.pt", spec="graspd-grasp-features/0"))


HERE = Path(__file__).resolve().parent


def main() -> None:
    out_dir = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE.parents[1] / "target" / "testdata"
    out_dir.mkdir(parents=True, exist_ok=True)
    out = out_dir / "affine.pt"
    torch.jit.script(Affine()).save(str(out))
    shutil.copyfile(HERE / "affine.toml", out_dir / "affine.toml")
    write_grasp_models(out_dir / "grasp_models")
    print(f"wrote {out} and its manifest, and {out_dir / 'grasp_models'}")


if __name__ == "__main__":
    main()
