"""The embedded driving backend: Bench2Drive-like route runs on highway-env, no CARLA server needed.

Light module (no numpy-heavy, pygame or highway-env imports). The pieces:

* :mod:`.scenarios` - the route scenarios (seen and unseen variants) and the scene builders;
* :mod:`.env` - the simulator wrapper: CARLA-style 7-vector controls, 180x320 forward-looking renders,
  route completion and Leaderboard-2.0-style infractions;
* :mod:`.expert` - the rule-based expert driver (IDM speed control, yielding, gap acceptance, pure pursuit);
* :mod:`.gaze_model` - the synthetic gaze of the expert (fixations, saccades, blinks, tracker noise);
* :mod:`.generate` - demonstrations in the official GABRIL CARLA layout, cached under the data root;
* :mod:`.evaluate` - batched route runs of a policy, scored with the Leaderboard 2.0 driving score.

See ``docs/driving.md`` (embedded part) for the protocol and the differences from CARLA.
"""

from __future__ import annotations

#: Bumped whenever scenarios, expert, gaze model or rendering change what the generator writes.
GENERATOR_VERSION = 4  # 3: floor redesign (merge run-out, inflow and braking car; roundabout inner-lane exits; expert room behind halted cars); 4: the expert yields to ring cars about to cross its lane

#: Agent (policy) steps per simulated second; the simulator integrates at SIMULATION_HZ.
POLICY_HZ = 10
SIMULATION_HZ = 20

#: Observation geometry: 2 stacked grayscale frames (current last), 180 x 320 like the official CARLA data.
FRAME_H = 180
FRAME_W = 320
FRAME_STACK = 2

#: First evaluation seed, as the official ``Task_to_Route`` "start seed for test".
EVAL_START_SEED = 400
#: First demonstration seed (the official demonstrations use seeds 200..219 per route).
DEMO_START_SEED = 200

__all__ = ["GENERATOR_VERSION", "POLICY_HZ", "SIMULATION_HZ", "FRAME_H", "FRAME_W", "FRAME_STACK",
           "EVAL_START_SEED", "DEMO_START_SEED"]
