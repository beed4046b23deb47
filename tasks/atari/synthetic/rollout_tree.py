"""A memo of emulator steps from the current real state: the planner's and the gaze probe's rollouts share it.

The expert's rollouts are deterministic (ALE sticky probability 0, state restored before each), so two rollouts
that apply the same actions from the same emulator state go through the same states and earn the same rewards.
The planner nevertheless re-simulated every candidate plan from scratch: the mutations of the previous best plan
share a prefix with it, the previous decision already simulated most of the plan it committed to, the gaze
probe holds the same first actions the per-action candidates start with, and many actions do nothing different
from another one at a given moment (FIRE while a shot is in flight, a direction into a wall, any key during a
pause). :class:`RolloutTree` emulates each distinct step once:

* a **node** is an emulator state (``ALEState`` after the step, lives, game over, RAM), an **edge** (node,
  action) holds the step's reward and, once the probe asked for it, its screen;
* **transpositions**: when an action leads to exactly the state a sibling action led to (``ALEState.equals``
  compares the serialised emulator), both edges point to the same node, so everything below it is shared;
* after every real step the tree moves its root to the node of the executed action **only if** that node's
  state equals the real state, which holds whenever the sticky-action wrapper did not change what the emulator
  did. Otherwise it starts afresh.

Every value read from the tree is therefore what re-simulating would return (the emulator is deterministic
given its serialised state, which ``cloneState``/``restoreState`` rollouts already rely on), and the recorded
episodes stay bit-identical (``tests/synthetic/test_bit_identical.py``). Screens are kept per edge, not per
node: two inputs that end in the same state may still have drawn different frames.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["RolloutTree", "Node"]


class Node:
    """An emulator state reached by the planner or the probe, with its outgoing edges."""

    __slots__ = ("state", "lives", "over", "ram", "children", "rewards", "screens")

    def __init__(self, state: Any, lives: int, over: bool, ram: np.ndarray | None) -> None:
        self.state = state  # ALEState
        self.lives = lives
        self.over = over
        self.ram = ram  # RAM in this state (np.uint8, never written to)
        self.children: dict[int, Node] = {}  # action index -> node it leads to
        self.rewards: dict[int, int] = {}  # action index -> summed raw-frame reward of the step
        self.screens: dict[int, np.ndarray] = {}  # action index -> max of the step's last two grey raw screens


class RolloutTree:
    """Prefix graph of simulated agent steps from the current real emulator state (see the module docstring).

    Args:
        ale: the ``ale_py.ALEInterface`` the real env runs on.
        action_set: the minimal action set (index -> ``ale_py.Action``).
        frame_skip: raw frames per agent step.
        merge: share the node of sibling actions that reach the same state (transpositions).
    """

    def __init__(self, ale: Any, action_set: Any, frame_skip: int = 4, merge: bool = True) -> None:
        self.ale = ale
        self.action_set = list(action_set)
        self.frame_skip = int(frame_skip)
        self.merge = bool(merge)
        self.root: Node | None = None
        self._at: Node | None = None  # the node whose state the emulator holds now (None: unknown)
        # Transposition table: episode frame number -> RAM bytes -> nodes (equal states have equal frame numbers
        # and RAM, so only those need the full comparison). Frames before the root's are pruned at sync().
        self._table: dict[int, dict[bytes, list[Node]]] = {}
        self.steps_emulated = 0  # agent steps actually run on the emulator
        self.steps_served = 0  # agent steps asked for by rollouts and probes
        self.merged = 0  # steps whose state equalled a sibling's (their subtrees are shared from then on)
        self.roots_kept = 0  # real steps after which the tree was kept (state matched)
        self.roots_new = 0

    # ------------------------------------------------------------------ root
    def reset(self) -> None:
        """Forget everything (episode start)."""
        self.root = None
        self._at = None
        self._table.clear()

    def _node_here(self, state: Any) -> Node:
        ale = self.ale
        return Node(state, int(ale.lives()), bool(ale.game_over()), ale.getRAM())

    def sync(self, action: int | None = None) -> Node:
        """Make the root the emulator's current state; call after every real step (``action``: the one taken).

        Keeps what was simulated below ``action`` when that state equals the real state, else starts afresh.
        """
        state = self.ale.cloneState()
        root = self.root
        if root is not None:
            nxt = root if action is None else root.children.get(int(action))
            if nxt is not None and nxt.state.equals(state):
                if nxt is not root:
                    self.roots_kept += 1
                    self._prune()
                self.root = self._at = nxt  # the siblings are dropped with the old root
                return nxt
        self._table.clear()
        self.root = self._at = self._node_here(state)
        self.roots_new += 1
        return self.root

    def _prune(self) -> None:
        now = int(self.ale.getEpisodeFrameNumber())
        for f in [f for f in self._table if f <= now]:
            del self._table[f]

    def restore_root(self) -> None:
        """Put the emulator back in the root's state (what every rollout and probe leaves behind)."""
        assert self.root is not None
        self.ale.restoreState(self.root.state)
        self._at = self.root

    # ------------------------------------------------------------------ simulation
    def step(self, parent: Node, action: int, screen: bool = False) -> Node:
        """The node ``action`` leads to from ``parent`` (emulated if new; ``screen``: also the probe's screen).

        The step's reward is ``parent.rewards[action]``, its screen ``parent.screens[action]``.
        """
        self.steps_served += 1
        c = parent.children.get(action)
        if c is not None and (not screen or action in parent.screens):
            return c
        # New, or simulated without the screen the probe now wants (then the step runs again, only for it).
        ale, fs = self.ale, self.frame_skip
        if self._at is not parent:
            ale.restoreState(parent.state)
        A = self.action_set[action]
        r = 0
        prev = None
        for i in range(fs):
            r += ale.act(A)
            if screen and i == fs - 2:
                prev = ale.getScreenGrayscale()
        self.steps_emulated += 1
        if screen:
            scr = ale.getScreenGrayscale()
            parent.screens[action] = np.maximum(scr, prev) if prev is not None else scr
        if c is None:
            state = ale.cloneState()
            if self.merge:
                # Another action sequence already reached this very state (an input that changed nothing the
                # emulator keeps, or paths that converged): share its node and everything below it.
                ram = ale.getRAM()
                same = self._table.setdefault(int(ale.getEpisodeFrameNumber()), {}).setdefault(ram.tobytes(), [])
                for other in same:
                    if other.state.equals(state):
                        c = other
                        self.merged += 1
                        break
                if c is None:
                    c = Node(state, int(ale.lives()), bool(ale.game_over()), ram)
                    same.append(c)
            else:
                c = self._node_here(state)
            parent.children[action] = c
            parent.rewards[action] = r
        self._at = c
        return c

    def stats(self) -> dict[str, int]:
        return {"steps_emulated": self.steps_emulated, "steps_served": self.steps_served, "merged": self.merged,
                "roots_kept": self.roots_kept, "roots_new": self.roots_new}
