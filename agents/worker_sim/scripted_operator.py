"""The scripted operator as an agent: a person at the controls, over Zenoh.

Subscribes P/worker/state (what the robot's driver reports) and P/sim/clock
(which scenario and episode is on, as a person sees the site being reset);
publishes P/worker/cmd, one command per state received. The plan and its
logic are `ScriptedOperator`, the same code the in-process runs use. It never
reads ground truth; the layout it knows is the one the scenario and the
episode's seed give, as a person knows the site.
"""

from __future__ import annotations

import time

from agents.worker_sim.config import ScriptedOperatorConfig
from agents.worker_sim.operator import ScriptedOperator as OperatorPolicy
from agents.worker_sim.scenario import ScenarioSpec, load_scenario, resolve
from team import keys
from team.agent import Agent


class ScriptedOperator(Agent[ScriptedOperatorConfig]):
    Config = ScriptedOperatorConfig

    def setup(self) -> None:
        self.spec: ScenarioSpec = load_scenario(self.config.scenario or self.team.scenario)
        self.states = self.bus.subscribe(keys.WORKER_STATE, mode="latest")
        self.clocks = self.bus.subscribe(keys.SIM_CLOCK, mode="latest")
        self.pub_cmd = self.bus.publisher(keys.WORKER_CMD)
        self.episode = -1
        self.policy: OperatorPolicy | None = None
        self.last_stamp = -1.0

    def step(self) -> None:
        clock = self.clocks.take()
        if clock is not None and clock.scenario == self.spec.name and clock.episode != self.episode:
            self.episode = clock.episode
            self.policy = OperatorPolicy(self.spec, resolve(self.spec, self.episode))
            self.last_stamp = -1.0
            self.log.info("episode %d of %s: starting the plan", self.episode, self.spec.name)
        state = self.states.take()
        if state is None or self.policy is None:
            return
        if state.stamp < self.last_stamp:  # the site was reset under us: wait for the clock
            return
        self.last_stamp = state.stamp
        with self.sections.section("think"):
            cmd = self.policy.command(state, sent_wall=time.time())
        self.pub_cmd.put(cmd)

    def info(self) -> dict[str, str]:
        policy = self.policy
        if policy is None:
            return {"scenario": self.spec.name, "step": "waiting for the simulator"}
        return {
            "scenario": self.spec.name,
            "episode": str(self.episode),
            "step": f"{policy.step_index}:{policy.step_name}",
            "phase": policy.phase.value,
            "done": str(policy.done),
            "failed": policy.failed,
        }
