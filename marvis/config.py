"""Settings dataclasses from TOML files and the command line, shared by `marvis train` and `marvis train-flow`."""

import tomllib
from dataclasses import asdict, fields
from pathlib import Path

from marvis.errors import MarvisError


def read_toml(path: Path, what: str) -> dict:
    """A TOML file's table, or a one-line error naming the file as `what`."""
    try:
        return tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise MarvisError(f"cannot read {what} {path}: {exc}") from None


def read_settings_file(path: str | Path, config_class: type, what: str) -> dict:
    """`config_class` fields from a TOML file (keys are the field names); `what` names them in errors."""
    path = Path(path)
    values = read_toml(path, "config")
    known = {f.name for f in fields(config_class)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise MarvisError(f"{path}: unknown {what} {unknown}; known: {sorted(known)}")
    return values


def settings_with_overrides(config_class: type, base: dict, **overrides):
    """A `config_class` from a config file's values and the command line's (those that are not None win)."""
    return config_class(**{**base, **{name: value for name, value in overrides.items() if value is not None}})


def check_resumable(config, saved: dict, path: Path, resumable: tuple[str, ...]) -> None:
    """Refuses to resume a run whose settings, other than the `resumable` ones, differ from the checkpoint's."""
    current, saved_config = asdict(config), asdict(type(config)(**saved))
    changed = [name for name in current if name not in resumable and current[name] != saved_config[name]]
    if changed:
        raise MarvisError(
            f"--resume: {path} was trained with other settings "
            f"({', '.join(f'{n}={saved_config[n]!r}' for n in changed)}); use the same ones or a new --out"
        )


def check_same_datasets(saved: dict, path: Path, manifest_hashes: list[str], build_hashes: list[str]) -> None:
    """Refuses to resume from a checkpoint `saved` of other datasets (their manifests or scene.json files)."""
    # A checkpoint older than the build hash is checked by its manifest alone.
    if (saved["dataset_manifest_sha256"], saved.get("dataset_build_sha256", build_hashes)) != (
        manifest_hashes,
        build_hashes,
    ):
        raise MarvisError(
            f"--resume: the datasets changed since {path} was written (their manifests or scene.json "
            f"files differ); start a new run with another --out"
        )
