"""What an operator edits: launch manifests and Zenoh configs (no code; installed as data of this package)."""
