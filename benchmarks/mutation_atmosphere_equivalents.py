"""The atmosphere's mutants judged equivalent in benchmarks/mutation_equivalent.toml,
checked: each is planted in a copy of ``deployjax/`` and the three functions of the
U.S. 1976 and constant atmospheres, their first and second derivatives in reverse
and forward mode, at 185 altitudes, are compared bit for bit with the unmutated
module's.

    python benchmarks/mutation_atmosphere_equivalents.py

(a few minutes on 2 cores; prints one line per mutant).
"""

import json
import pathlib
import shutil
import subprocess
import sys
import tempfile

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
MUTANTS = [
    ("safe_lapse = jnp.where(isothermal, 1.0, lapse)", "1.0", "2.0"),
    ("safe_lapse = jnp.where(isothermal, 1.0, lapse)", "1.0", "0.0"),
    ("safe_ratio = jnp.where(isothermal, 1.0, t_base / t_m)", "1.0", "2.0"),
    ("safe_ratio = jnp.where(isothermal, 1.0, t_base / t_m)", "1.0", "0.0"),
    (
        "return self.density + 0.0 * jnp.asarray(altitude, dtype=float)",
        "+ 0.0",
        "- 0.0",
    ),
    (
        "return self.pressure + 0.0 * jnp.asarray(altitude, dtype=float)",
        "+ 0.0",
        "- 0.0",
    ),
]
PROBE = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
import jax, numpy as np
jax.config.update("jax_enable_x64", True)
import deployjax as dj
zs = list(np.linspace(-500.0, 90e3, 181)) + [11019.067, 20063.1, 15e3, 49e3]
out = []
for atm in (dj.US1976Atmosphere(), dj.ConstantAtmosphere(density=0.004, pressure=287.0)):
    for name in ("density_at", "pressure_at", "temperature_at"):
        f = getattr(atm, name, None)
        if f is None: continue
        for z in zs:
            z = float(z)
            vals = [f(z), jax.grad(f)(z), jax.grad(jax.grad(f))(z),
                    jax.jvp(f, (z,), (1.0,))[1], jax.jacfwd(jax.jacrev(f))(z)]
            out.append([float(v) for v in vals])
print(json.dumps(out))
"""


def probe(root: pathlib.Path) -> list:
    """The probe's figures, computed with the ``deployjax`` found in ``root``."""
    done = subprocess.run(
        [sys.executable, "-c", PROBE, str(root)],
        capture_output=True,
        text=True,
        cwd=tempfile.gettempdir(),
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout)


def main() -> None:
    with tempfile.TemporaryDirectory() as scratch:
        copy = pathlib.Path(scratch)
        shutil.copytree(ROOT / "deployjax", copy / "deployjax")
        source = copy / "deployjax" / "_model" / "atmosphere.py"
        original = source.read_text()
        base = np.array(probe(copy))
        for line, old, new in MUTANTS:
            assert original.count(line) == 1, line
            source.write_text(original.replace(line, line.replace(old, new, 1)))
            got = np.array(probe(copy))
            source.write_text(original)
            same = (base == got) | (np.isnan(base) & np.isnan(got))
            print(
                f"{line!r} {old} -> {new}: bit-equal {bool(same.all())} "
                f"({int((~same).sum())} of {same.size} figures differ; NaN in the "
                f"mutant {int(np.isnan(got).sum())}, unmutated {int(np.isnan(base).sum())})"
            )


if __name__ == "__main__":
    main()
