"""api.settings: one factory from arguments and an environment mapping."""

from __future__ import annotations

import argparse

import pytest

from api.settings import Settings, settings_from
from gcs import serve_cmd


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    serve_cmd.add_arguments(parser)
    return parser.parse_args(list(argv))


def test_defaults_without_arguments_or_environment() -> None:
    s = settings_from(_args(), {})
    assert s == Settings(host="127.0.0.1", port=8000, database_url="sqlite:///gcs.db",
                         token=None, plan_workers=2)


def test_token_comes_from_the_given_environment_mapping() -> None:
    assert settings_from(_args(), {"GCS_TOKEN": "from-env"}).token == "from-env"
    assert settings_from(_args("--token", "from-flag"), {"GCS_TOKEN": "from-env"}).token \
        == "from-flag"
    assert settings_from(_args(), {"GCS_TOKEN": ""}).token is None


def test_arguments_set_host_port_database_and_workers() -> None:
    s = settings_from(_args("--host", "0.0.0.0", "--port", "9001", "--db",
                            "sqlite:////tmp/x.db", "--plan-workers", "3"), {})
    assert (s.host, s.port, s.database_url, s.plan_workers) == (
        "0.0.0.0", 9001, "sqlite:////tmp/x.db", 3)


def test_any_object_with_missing_attributes_counts_as_defaults() -> None:
    assert settings_from(None, {}) == Settings()


def test_token_is_not_in_repr() -> None:
    assert "s3cret" not in repr(Settings(token="s3cret"))


@pytest.mark.parametrize("changes, field", [
    ({"port": 70000}, "port"), ({"plan_workers": 0}, "plan_workers"),
    ({"database_url": ""}, "database_url"), ({"token": "  "}, "token")])
def test_bad_settings_are_refused_naming_the_field(changes: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        Settings(**changes)


def test_serve_refuses_a_newer_database_with_exit_2(tmp_path) -> None:
    import io

    from sqlalchemy import create_engine, text

    path = tmp_path / "newer.db"
    engine = create_engine(f"sqlite:///{path}")
    with engine.begin() as conn:
        conn.execute(text("CREATE TABLE schema_version (id INTEGER PRIMARY KEY, version INT)"))
        conn.execute(text("INSERT INTO schema_version VALUES (1, 99)"))
    engine.dispose()
    out, err = io.StringIO(), io.StringIO()
    code = serve_cmd.run(_args("--db", f"sqlite:///{path}", "--port", "0"), out, err)
    assert code == 2
    assert "schema version 99" in err.getvalue()
    assert "refusing to touch it" in err.getvalue()
