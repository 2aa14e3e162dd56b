"""Regenerate tests/regression/golden/*.h5 from the current code (a deliberate act: say why in the commit)."""
from pathlib import Path

import h5py

from golden_cases import CASES

if __name__ == "__main__":
    folder = Path(__file__).parent / "golden"
    folder.mkdir(exist_ok=True)
    for name, case in CASES.items():
        data = case()
        with h5py.File(folder / f"{name}.h5", "w") as f:
            for k, v in data.items():
                f.create_dataset(k, data=v)
        print(f"wrote {folder / (name + '.h5')}: {', '.join(data)}")
