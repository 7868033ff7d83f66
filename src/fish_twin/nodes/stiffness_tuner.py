"""stiffness_tuner: the optimal AES stiffness κ1* from live statistics or from the model.

Services (std_srvs/Trigger):
- ``~/tune``: κ1* and its report as YAML in the response message. ``source: live`` uses the
  latest ``motor/power_stats`` window (var A, cov(A,B), var B; M13–M14); ``source: model``
  runs the offline model at the ``frequency_hz`` and ``pes_stiffness`` parameters.
  With ``interval: true`` it adds 95 % intervals of κ1*, its stock thickness and f_max from the
  parameter file's posterior covariance (:mod:`fish_twin.model.tune_interval`).
- ``~/apply``: sets motor_power's ``aes_stiffness`` to the best stock thickness's κ1 (M19)
  through its parameter service.
The last κ1* is published on ``tuner/optimal_aes_stiffness`` (Float64, transient-local).
Errors (no statistics yet, model failure, motor_power unreachable) answer success=false with
the reason; the node keeps running.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from typing import Any

import yaml
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from fish_twin.interfaces import MOTOR_POWER_STATS, TUNER_OPTIMUM
from fish_twin.live.power_window import PowerSource, PowerStats
from fish_twin.model.analysis import Objective, TuneResult, tune, tune_from_quadratic
from fish_twin.model.errors import FishTwinError
from fish_twin.model.params import FishParams, ModelConvention
from fish_twin.model.stiffness import VarianceQuadratic, aes_stiffness_bounds
from fish_twin.model.tune_interval import tune_intervals
from fish_twin.nodes.diagnostics import OK, WARN
from fish_twin.nodes.parameters import ParamSpec
from fish_twin.nodes.qos import qos_profile
from fish_twin.nodes.run import run_node
from fish_twin.nodes.twin_node import TwinNode


class TuneSource(str, enum.Enum):
    """Where κ1* comes from (the ``source`` parameter)."""

    LIVE = "live"
    """The latest ``motor/power_stats`` window, whatever its power source."""
    MEASURED = "measured"
    """The same, required to come from measured motor power."""
    MODEL = "model"
    """The offline model at ``frequency_hz`` and ``pes_stiffness``."""


def specs(fish: FishParams) -> tuple[ParamSpec, ...]:
    """The node's parameters; defaults come from the fish parameter file."""
    return (
        ParamSpec("source", "live", "where κ1* comes from: the latest statistics (live), the same but required "
                  "to come from measured motor power (measured), or the offline model",
                  choices=tuple(s.value for s in TuneSource)),
        ParamSpec("frequency_hz", 6.0, "frequency for source model", "Hz", 0.05, 30.0),
        ParamSpec("pes_stiffness", fish.pes_stiffness, "PES stiffness κ2 for source model", "N m", 1e-3, 100.0),
        ParamSpec("objective", "variance", "what κ1 minimises (peak-to-peak needs source model)",
                  choices=tuple(o.value for o in Objective)),
        ParamSpec("model_convention", fish.model.model_convention.value, "convention of the model source",
                  choices=tuple(c.value for c in ModelConvention)),
        ParamSpec("motor_power_node", "motor_power", "node whose aes_stiffness ~/apply sets (relative names "
                  "resolve in this node's namespace)"),
        ParamSpec("apply_timeout_s", 5.0, "how long ~/apply waits for the parameter service", "s", 0.1, 60.0),
        ParamSpec("interval", False, "~/tune also reports 95 % intervals of κ1*, its stock thickness and f_max "
                  "from the parameter file's posterior covariance (the model at the tuned condition; seconds)"),
        ParamSpec("stats_timeout_s", 5.0, "live statistics older than this plus their window's duration are "
                  "stale: ~/tune refuses them", "s", 0.1, 3600.0),
    )


def _reason(exc: Exception) -> str:
    return str(exc) if isinstance(exc, (FishTwinError, ValueError)) else f"{type(exc).__name__}: {exc}"


def _yaml(data: dict[str, Any]) -> str:
    clean = {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in data.items()}
    return str(yaml.safe_dump(clean, sort_keys=False, allow_unicode=True))


class StiffnessTuner(TwinNode):
    """The ``stiffness_tuner`` node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("stiffness_tuner", specs, **kwargs)
        self.stats: PowerStats | None = None
        self._stats_received_ns: int | None = None
        self.result: TuneResult | None = None
        self._bounds_cache: dict[tuple[float, float], tuple[float, float]] = {}
        self._pub = self.publisher(Float64, TUNER_OPTIMUM)
        self.create_subscription(Float64MultiArray, MOTOR_POWER_STATS.name, self.on_stats,
                                 qos_profile(MOTOR_POWER_STATS))
        self.create_service(Trigger, "~/tune", self.on_tune)
        self.create_service(Trigger, "~/apply", self.on_apply)
        target = self.param("motor_power_node")
        # Its own callback group: the response (and the timeout) must run while ~/apply awaits.
        self._apply_group = MutuallyExclusiveCallbackGroup()
        self._set_client: Any = self.create_client(SetParameters, f"{target}/set_parameters",
                                              callback_group=self._apply_group)

    def on_stats(self, msg: Float64MultiArray) -> None:
        """Keep the newest ``motor/power_stats`` window (refused if malformed)."""
        try:
            self.stats = PowerStats.from_list(list(msg.data))
            self._stats_received_ns = self.get_clock().now().nanoseconds
        except ValueError as exc:
            self.diagnostics.refuse("bad_stats", str(exc))

    def _stats_age_s(self) -> float | None:
        if self._stats_received_ns is None:
            return None
        return (self.get_clock().now().nanoseconds - self._stats_received_ns) * 1e-9

    def _live(self) -> TuneResult:
        s = self.stats
        age = self._stats_age_s()
        if s is not None and age is not None and age > self.param("stats_timeout_s") + s.window_duration_s:
            raise FishTwinError(f"the newest motor/power_stats arrived {age:.1f} s ago (stale: more than "
                                f"stats_timeout_s {self.param('stats_timeout_s'):g} s + its window's "
                                f"{s.window_duration_s:.3g} s); is the command stream still flowing?")
        if s is None:
            raise FishTwinError("no motor/power_stats received yet (is motor_power running and has a "
                                "whole window of cycles passed?)")
        if self.param("objective") != Objective.VARIANCE.value:
            raise FishTwinError("the peak-to-peak objective needs the cycle's samples: use source model")
        if self._source() is TuneSource.MEASURED and s.power_source is not PowerSource.MEASURED:
            raise FishTwinError("the latest statistics come from the twin's own power: set motor_power's "
                                "power_source to measured and publish motor/power_measured or motor/state_measured")
        if s.b_var <= 0.0:
            raise FishTwinError("statistics have var B = 0 (motor not turning?)")
        key = (round(s.frequency_hz, 6), round(s.pes_stiffness, 9))
        if key not in self._bounds_cache:
            self._bounds_cache[key] = aes_stiffness_bounds(self.fish, s.frequency_hz, s.pes_stiffness)
        lower, upper = self._bounds_cache[key]
        quad = VarianceQuadratic(s.a_var, s.ab_cov, s.b_var)
        return tune_from_quadratic(self.fish, quad, frequency_hz=s.frequency_hz, pes_stiffness=s.pes_stiffness,
                                   lower=lower, upper=upper,
                                   power_mean=s.a_mean, convention=ModelConvention(self.param("model_convention")))

    def _model(self) -> TuneResult:
        return tune(self.fish, self.param("frequency_hz"), self.param("pes_stiffness"),
                    objective=Objective(self.param("objective")),
                    convention=ModelConvention(self.param("model_convention")))

    def _source(self) -> TuneSource:
        return TuneSource(self.param("source"))

    def compute(self) -> dict[str, Any]:
        """κ1* and its report from the configured source; publishes the optimum."""
        source = self._source()
        result = self._model() if source is TuneSource.MODEL else self._live()
        self.result = result
        self._pub.publish(Float64(data=result.aes_stiffness_optimal))
        report = {"source": source.value, **result.as_dict(),
                  "aes_thickness_optimal_mm": result.aes_thickness_optimal * 1e3,
                  "stock_thickness_mm": result.stock_thickness * 1e3}
        if self.param("interval"):
            report["interval_95"] = self._intervals(result)
        if source is not TuneSource.MODEL and self.stats is not None:
            report.update(window_start_s=self.stats.window_start_s, window_cycles=self.stats.cycles,
                          installed_aes_stiffness=self.stats.aes_stiffness,
                          live_power_var=self.stats.power_var,
                          power_source="measured" if self.stats.power_source is PowerSource.MEASURED else "twin")
        return report

    def _intervals(self, result: TuneResult) -> dict[str, Any]:
        """The model's intervals at the tuned (f, κ2); the parameter file must carry its covariance."""
        if self.fish.uncertainty is None:
            raise FishTwinError(f"interval: {self.fish.source} has no uncertainty section (use a file written "
                                "by fish-twin calibrate, e.g. config/fish.yaml)")
        objective = Objective(self.param("objective")) if self._source() is TuneSource.MODEL else Objective.VARIANCE
        out = {"of": "model", **tune_intervals(self.fish, result.frequency_hz, result.pes_stiffness,
                                               objective=objective,
                                               convention=ModelConvention(self.param("model_convention")))}
        if "warning" in out:
            self.get_logger().warning(f"interval {out['warning']}")
        return out

    def on_tune(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """``~/tune``: the report as YAML, or success=false with the reason."""
        try:
            response.message = _yaml(self.compute())
            response.success = True
        except Exception as exc:
            response.success, response.message = False, _reason(exc)
            self.get_logger().warning(f"tune failed: {response.message}")
        return response

    async def on_apply(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """``~/apply``: set motor_power's ``aes_stiffness`` to the stock optimum (M19)."""
        try:
            report = self.compute()
        except Exception as exc:
            response.success, response.message = False, _reason(exc)
            return response
        kappa = report["stock_stiffness"]
        if not math.isfinite(kappa):
            response.success, response.message = False, "no stock thickness fits within the bounds"
            return response
        if not self._set_client.service_is_ready():
            response.success = False
            response.message = f"parameter service {self._set_client.srv_name} not available"
            return response
        req = SetParameters.Request(parameters=[ParameterMsg(
            name="aes_stiffness", value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=kappa))])
        future = self._set_client.call_async(req)

        def give_up() -> None:
            timer.cancel()
            if not future.done():
                self._set_client.remove_pending_request(future)
                future.cancel()
        timer = self.create_timer(self.param("apply_timeout_s"), give_up, callback_group=self._apply_group)
        result = await future
        self.destroy_timer(timer)
        if result is None:
            response.success = False
            response.message = f"no answer from {self._set_client.srv_name} within {self.param('apply_timeout_s')} s"
            return response
        outcome = result.results[0] if result.results else None
        if outcome is None or not outcome.successful:
            response.success = False
            response.message = f"motor_power refused aes_stiffness = {kappa}: {outcome.reason if outcome else '?'}"
            return response
        response.success = True
        response.message = _yaml({**report, "applied_aes_stiffness": kappa,
                                  "applied_to": self._set_client.srv_name})
        self.get_logger().info(f"applied κ1 = {kappa:.6g} N m (stock {report['stock_thickness_mm']:.1f} mm)")
        return response

    def diagnostic_report(self) -> tuple[int, str, dict[str, Any]]:
        """The node's status for ``/diagnostics``: (level, message, values)."""
        values: dict[str, Any] = {"source": self.param("source"), "have_stats": self.stats is not None}
        if self.result is not None:
            values.update(aes_stiffness_optimal=self.result.aes_stiffness_optimal,
                          eta_r=self.result.eta_r)
        if self._source() is not TuneSource.MODEL and self.stats is None:
            return WARN, "waiting for motor/power_stats", values
        return OK, "ready", values


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until a stop signal; the exit code (see :func:`~fish_twin.nodes.run.run_node`)."""
    return run_node(StiffnessTuner, args)


if __name__ == "__main__":
    raise SystemExit(main())
