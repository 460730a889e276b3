"""The presets' generated models (package data ``servogen.generated``), written by
``make generate`` (``servogen generate --all --out generated``); one folder per preset.
Not edited by hand: the golden test regenerates every folder and compares."""
