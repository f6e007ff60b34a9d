"""Writes the tiny TorchScript modules the server's tests load (``affine.pt``) into a models
folder with their manifests (default ``target/testdata``, outside the tracked tree).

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


HERE = Path(__file__).resolve().parent


def main() -> None:
    out_dir = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE.parents[1] / "target" / "testdata"
    out_dir.mkdir(parents=True, exist_ok=True)
    out = out_dir / "affine.pt"
    torch.jit.script(Affine()).save(str(out))
    shutil.copyfile(HERE / "affine.toml", out_dir / "affine.toml")
    print(f"wrote {out} and its manifest")


if __name__ == "__main__":
    main()
