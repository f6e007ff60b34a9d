"""The committed ``graspd.v1`` stubs must be exactly what ``proto/`` generates."""

from pathlib import Path

from graspd import protogen


def test_committed_stubs_match_the_proto_files(tmp_path: Path) -> None:
    generated = protogen.generate(tmp_path)
    assert generated, "no stubs generated"
    committed_dir = protogen.PACKAGE_DIR / "v1"
    committed = sorted(
        p.name for p in committed_dir.iterdir() if p.name.endswith(protogen.GENERATED_SUFFIXES)
    )
    assert committed == [p.name for p in generated], "stub files differ: run `make proto`"
    for path in generated:
        ours = (committed_dir / path.name).read_bytes()
        assert ours == path.read_bytes(), f"{path.name} is stale: run `make proto`"


def test_every_proto_file_has_stubs() -> None:
    names = {p.stem for p in protogen.proto_files()}
    assert names == {"geometry", "kinematics", "grasps", "policy", "service"}
    for name in names:
        assert (protogen.PACKAGE_DIR / "v1" / f"{name}_pb2.py").exists()
