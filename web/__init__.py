"""The studio's browser face: a viser view that reads pipeline snapshots and posts commands back."""
