"""The parameters the trade study sweeps (``deployjax trade --sweep``): their names,
axis labels and default factors. Plain data, so that the command line builds its
parser without loading JAX."""

#: The sweeps of ``deployjax trade --sweep``: name -> (axis label, default factors of
#: the case's own value).
SWEEPS: dict[str, tuple[str, tuple[float, ...]]] = {
    "ballistic-coefficient": (
        "vehicle ballistic coefficient m / (C_D A) (kg/m^2)",
        (0.33, 0.5, 0.7, 1.0, 1.4, 2.0, 3.0),
    ),
    "deployment-time": (
        "allowed deployment time max_deployment_time (s)",
        (0.5, 0.7, 1.0, 1.4, 2.0, 3.0),
    ),
}
