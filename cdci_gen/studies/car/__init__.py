"""The car study (docs/car-study.md): CommonRoad's single-track car on three drives."""
