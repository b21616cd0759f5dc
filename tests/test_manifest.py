"""Standard datasets regenerate bit for bit from the manifest."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from idrl.data.manifest import (
    ManifestEntry,
    make,
    read_manifest,
    recorded_hardware,
    standard_status,
    version_differences,
    write_manifest,
)
from idrl.envs import DEFAULT_TASK
from idrl.errors import IdrlError


def test_make_records_then_reproduces_the_checksum(tmp_path: Path) -> None:
    manifest = tmp_path / "manifest.json"
    entry = ManifestEntry(id="idrl/pendulum-v1-d3-random-v0", env_id="Pendulum-v1", delay=3, episodes=4,
                          num_envs=2, policy="random", pre_actions="random")  # fmt: skip
    write_manifest([entry], manifest)
    _, first, matches = make(entry.id, str(tmp_path / "a"), record=True, manifest=manifest, progress=False)
    assert matches is None
    recorded = read_manifest(manifest)[0]
    assert recorded.checksum == first and recorded.software["minari"] and recorded.subsets == {}
    assert recorded.hardware == recorded_hardware() and recorded.hardware["torch_cpu"]
    _, second, matches = make(entry.id, str(tmp_path / "b"), manifest=manifest, progress=False)
    assert second == first and matches is True
    assert version_differences(recorded) == []
    older = {**recorded.software, "mujoco": "0.0.1"}
    assert version_differences(replace(recorded, software=older)) == [
        f"mujoco 0.0.1 (here {recorded.software['mujoco']})"
    ]
    write_manifest([replace(recorded, checksum="sha256:0")], manifest)
    _, _, matches = make(entry.id, str(tmp_path / "c"), manifest=manifest, progress=False)
    assert matches is False
    with pytest.raises(IdrlError, match="not a standard dataset"):
        make("idrl/unknown-v0", manifest=manifest)
    made = [(e.id, here) for e, here in standard_status(str(tmp_path / "a"), manifest)]
    assert made == [(entry.id, True)]
    assert [here for _, here in standard_status(str(tmp_path / "empty"), manifest)] == [False]


def test_shipped_manifest_parses() -> None:
    entries = read_manifest()
    assert all(e.id.startswith("idrl/") and e.episodes == 1000 for e in entries)
    assert len({e.id for e in entries}) == len(entries)
    raw = json.loads((Path(__file__).parents[1] / "datasets" / "manifest.json").read_text())
    assert raw["format"] == 1


def test_the_setup_constraints_pin_the_software_of_the_grids_datasets() -> None:
    """`make setup` installs constraints.txt; on it the InvertedPendulum datasets (the demo's and the
    committed grid's) regenerate on the versions their checksums were recorded with."""
    lines = (Path(__file__).parents[1] / "constraints.txt").read_text().splitlines()
    pins = dict(line.lower().split("==") for line in lines if line and not line.startswith("#"))
    entries = [e for e in read_manifest() if e.env_id == DEFAULT_TASK]
    assert entries and "torch" not in pins  # the Makefile installs the CPU wheel itself
    for entry in entries:
        for name in ("numpy", "gymnasium", "mujoco", "minari", "h5py"):
            assert pins[name] == entry.software[name], (entry.id, name)


def test_expert_dataset_regenerates_identically(tmp_path: Path) -> None:
    """With the shipped InvertedPendulum-v4 D=5 expert: batched inference, same bytes twice."""
    manifest = tmp_path / "manifest.json"
    entry = ManifestEntry(id="idrl/invertedpendulum-v4-d5-expert-v0", env_id="InvertedPendulum-v4", delay=5,
                          episodes=3, num_envs=3)  # fmt: skip
    write_manifest([entry], manifest)
    _, first, _ = make(entry.id, str(tmp_path / "a"), record=True, manifest=manifest, progress=False)
    recorded = read_manifest(manifest)[0]
    assert recorded.expert_sha256 and recorded.checksum == first
    _, second, matches = make(entry.id, str(tmp_path / "b"), manifest=manifest, progress=False)
    assert matches is True and second == first


def test_a_shipped_expert_gets_its_standard_dataset_entry_once(tmp_path: Path) -> None:
    from idrl.data.manifest import add_standard

    manifest = tmp_path / "manifest.json"
    entry, added = add_standard("Hopper-v4", 5, manifest)
    assert added and entry.id == "idrl/hopper-v4-d5-expert-v0" and entry.episodes == 1000
    assert entry.checksum is None  # until `idrl datasets make ID --record`
    write_manifest([replace(entry, checksum="sha256:1")], manifest)
    again, added = add_standard("Hopper-v4", 5, manifest)
    assert not added and again.checksum == "sha256:1" and len(read_manifest(manifest)) == 1
    for env_id, delay in (("HalfCheetah-v4", 25), ("InvertedPendulum-v4", 10), ("HalfCheetah-v4", 10)):
        add_standard(env_id, delay, manifest)  # listed by task and delay, not in the order shipped
    assert [(e.env_id, e.delay) for e in read_manifest(manifest)] == [
        ("InvertedPendulum-v4", 10), ("Hopper-v4", 5), ("HalfCheetah-v4", 10), ("HalfCheetah-v4", 25)
    ]  # fmt: skip


def test_make_names_the_software_a_differing_dataset_was_made_with(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    from test_collect import refused

    from idrl.data import manifest as manifest_module

    manifest = tmp_path / "manifest.json"
    entry = ManifestEntry(id="idrl/pendulum-v1-d3-random-v0", env_id="Pendulum-v1", delay=3, episodes=2,
                          num_envs=2, policy="random", pre_actions="random", checksum="sha256:0",
                          software={"mujoco": "0.0.1"})  # fmt: skip
    monkeypatch.setattr(manifest_module, "MANIFEST", manifest)
    for extra in ([], ["--record"]):  # --record rewrites the entry: the line names the versions it had
        write_manifest([entry], manifest)
        root = str(tmp_path / f"root{len(extra)}")
        line = refused(
            capsys,
            "datasets",
            "make",
            entry.id,
            "--root",
            root,
            "--quiet",
            *extra,
            match="made with mujoco 0.0.1",
        )
        assert "install those versions" in line


@pytest.mark.parametrize(
    "hardware, match",
    [
        ({}, "does not say which CPU it was made on"),
        ({"cpu": "Some Other CPU"}, "it was made on cpu Some Other CPU (here "),
        (None, "on the same software and CPU: please report it"),  # None: this machine's
    ],
)
def test_a_differing_dataset_on_the_same_software_names_the_cpu(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture,
    hardware: dict | None,
    match: str,
) -> None:
    """Same versions, other bytes: torch's float kernels differ across CPUs, and the line says so."""
    from test_collect import refused

    from idrl.data import manifest as manifest_module
    from idrl.provenance import software_versions

    manifest = tmp_path / "manifest.json"
    entry = ManifestEntry(id="idrl/pendulum-v1-d3-random-v0", env_id="Pendulum-v1", delay=3, episodes=2,
                          num_envs=2, policy="random", pre_actions="random", checksum="sha256:0",
                          software=software_versions(),
                          hardware=recorded_hardware() if hardware is None else hardware)  # fmt: skip
    write_manifest([entry], manifest)
    monkeypatch.setattr(manifest_module, "MANIFEST", manifest)
    line = refused(
        capsys, "datasets", "make", entry.id, "--root", str(tmp_path / "r"), "--quiet", match=match
    )
    assert "install those versions" not in line
    if hardware is None:  # a fault: --record says so too, and leaves the manifest untouched
        written, text = manifest.stat().st_mtime_ns, manifest.read_text()
        args = ("datasets", "make", entry.id, "--root", str(tmp_path / "r2"), "--quiet", "--record")
        refused(capsys, *args, match=match)
        assert (manifest.stat().st_mtime_ns, manifest.read_text()) == (written, text)


def test_record_on_another_cpu_adds_its_checksum_and_keeps_the_manifests(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    """Same software, other CPU, other bytes: --record adds this CPU's checksum, which then verifies;
    a change of software replaces the record and drops the other CPUs' checksums (they were its)."""
    from idrl_cli.main import main
    from test_collect import refused

    from idrl.data import manifest as manifest_module
    from idrl.provenance import software_versions

    manifest = tmp_path / "manifest.json"
    elsewhere = {"cpu": "Some Other CPU", "torch_cpu": "AVX512"}
    entry = ManifestEntry(id="idrl/pendulum-v1-d3-random-v0", env_id="Pendulum-v1", delay=3, episodes=2,
                          num_envs=2, policy="random", pre_actions="random", checksum="sha256:0",
                          software=software_versions(), hardware=elsewhere)  # fmt: skip
    write_manifest([entry], manifest)
    monkeypatch.setattr(manifest_module, "MANIFEST", manifest)
    args = ["datasets", "make", entry.id, "--quiet", "--root"]
    assert main([*args, str(tmp_path / "a"), "--record"]) == 0
    here = recorded_hardware()
    assert f"recorded in the manifest as its checksum on {here['cpu']}" in capsys.readouterr().out
    recorded = read_manifest(manifest)[0]
    assert (recorded.checksum, recorded.hardware) == ("sha256:0", elsewhere)
    [other] = recorded.other_cpus
    assert other["hardware"] == here
    assert main(["datasets", "check", entry.id, "--root", str(tmp_path / "a")]) == 0  # verified in place
    assert (
        f"checksum     {other['checksum']} (the manifest's checksum for {here['cpu']}"
        in capsys.readouterr().out
    )
    assert main([*args, str(tmp_path / "b")]) == 0  # the same bytes again: verified against this CPU's
    out = capsys.readouterr().out
    assert f"{other['checksum']}: bit-identical to the manifest's checksum for {here['cpu']}" in out
    _, _, matches = make(
        entry.id, str(tmp_path / "c"), force=True, record=True, manifest=manifest, progress=False
    )
    assert matches is True and read_manifest(manifest)[0] == recorded  # a match records nothing new
    faulty = replace(recorded, other_cpus=[{**other, "checksum": "sha256:2"}])  # this CPU, other bytes
    write_manifest([faulty], manifest)
    refused(
        capsys, *args, str(tmp_path / "e"), "--record", match="on the same software and CPU: please report it"
    )
    assert read_manifest(manifest) == [faulty]  # a fault is not recorded
    stale = [{"checksum": "sha256:1", "hardware": {"cpu": "A Third CPU", "torch_cpu": "AVX2"}}]
    write_manifest(
        [replace(recorded, software={**recorded.software, "mujoco": "0.0.1"}, other_cpus=stale)], manifest
    )
    make(entry.id, str(tmp_path / "d"), record=True, manifest=manifest, progress=False)
    renewed = read_manifest(manifest)[0]
    assert renewed.checksum == other["checksum"] and renewed.hardware == here and renewed.other_cpus == []
