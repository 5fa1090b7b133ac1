"""Entry point of the ``wipservo`` command (filled in below)."""


def main() -> None:  # pragma: no cover - replaced as the CLI grows
    raise SystemExit("wipservo CLI not yet available")
