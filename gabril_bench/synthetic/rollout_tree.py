"""A memo of emulator steps from the current real state: the planner's and the gaze probe's rollouts share it.

The expert's rollouts are deterministic (ALE sticky probability 0, state restored before each), so two rollouts
that apply the same actions from the same state go through the same states and earn the same rewards. The
planner nevertheless re-simulated every candidate plan from scratch: the mutations of the previous best plan
share a prefix with it, the previous decision already simulated most of the plan it committed to, and the gaze
probe holds the same first actions the per-action candidates start with. :class:`RolloutTree` stores each
simulated agent step once, as a node of a prefix tree of action sequences rooted at the current real state:

* node = (reward of the step, lives and game-over after it, RAM after it, optionally the emulator state after
  it and the probe's screen of it), keyed by the action sequence from the root;
* after every real step the tree moves its root to the child of the executed action **only if** that child's
  emulator state equals the real state (``ALEState.equals``: the serialised emulator), which holds whenever the
  sticky-action wrapper did not change what the emulator did. Otherwise the tree starts afresh. The reuse is
  therefore exact: every value read from the tree is what re-simulating would return, and the recorded episodes
  stay bit-identical (``tests/synthetic/test_bit_identical.py``).

States are cloned only where a later rollout may branch (``cloneState`` costs about a third of an emulated frame):
at nodes marked by :meth:`RolloutTree.mark` (the branch points of a decision's candidate set) and at the first
``keep_depth`` levels (the probe's holds and the next roots). A node without a state is reached by restoring its
nearest ancestor that has one and re-emulating the steps in between.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["RolloutTree", "Node"]


class Node:
    """One simulated (or, before simulation, planned) agent step."""

    __slots__ = ("parent", "action", "depth", "children", "simulated", "reward", "lives", "over", "ram", "state",
                 "screen", "keep")

    def __init__(self, parent: Node | None, action: int, depth: int) -> None:
        self.parent = parent
        self.action = action
        self.depth = depth
        self.children: dict[int, Node] = {}
        self.simulated = False
        self.reward = 0  # summed raw-frame rewards of the step (an int, as ale.act returns)
        self.lives = 0
        self.over = False
        self.ram: np.ndarray | None = None
        self.state: Any = None  # ALEState after the step, or None
        self.screen: np.ndarray | None = None  # max of the step's last two grey raw screens (the probe's)
        self.keep = False  # clone the state when simulating (a later rollout branches here)


class RolloutTree:
    """Prefix tree of simulated agent steps from the current real emulator state (see the module docstring).

    Args:
        ale: the ``ale_py.ALEInterface`` the real env runs on.
        action_set: the minimal action set (index -> ``ale_py.Action``).
        frame_skip: raw frames per agent step.
        keep_depth: levels below the root whose states are always cloned.
    """

    def __init__(self, ale: Any, action_set: Any, frame_skip: int = 4, keep_depth: int = 4) -> None:
        self.ale = ale
        self.action_set = list(action_set)
        self.frame_skip = int(frame_skip)
        self.keep_depth = int(keep_depth)
        self.root: Node | None = None
        self._at: Node | None = None  # the node whose state the emulator holds now (None: unknown)
        self.steps_emulated = 0  # agent steps actually run on the emulator (re-emulation included)
        self.steps_served = 0  # agent steps read from the tree by rollouts and probes
        self.roots_kept = 0  # real steps after which the tree was kept (state matched)
        self.roots_new = 0

    # ------------------------------------------------------------------ root
    def reset(self) -> None:
        """Forget everything (episode start)."""
        self.root = None
        self._at = None

    def _new_root(self, state: Any) -> Node:
        ale = self.ale
        root = Node(None, -1, 0)
        root.simulated = True
        root.state = state
        root.lives = int(ale.lives())
        root.over = bool(ale.game_over())
        root.keep = True
        self.root = root
        self._at = root
        self.roots_new += 1
        return root

    def sync(self, action: int | None = None) -> Node:
        """Make the root the emulator's current state; call after every real step (``action``: the one taken).

        Keeps the subtree below ``action`` when its state equals the real state, else starts a new tree.
        """
        state = self.ale.cloneState()
        root = self.root
        if root is not None:
            if action is None:
                if root.state is not None and root.state.equals(state):
                    self._at = root
                    return root
            else:
                child = root.children.get(int(action))
                if child is not None and child.simulated and child.state is not None and child.state.equals(state):
                    child.parent = None  # drop the siblings
                    child.action = -1
                    child.keep = True
                    self._shift(child)
                    self.root = child
                    self._at = child
                    self.roots_kept += 1
                    return child
        return self._new_root(state)

    @staticmethod
    def _shift(root: Node) -> None:
        """Depths relative to the new root (iterative: the tree can be deep)."""
        stack = [root]
        while stack:
            n = stack.pop()
            n.depth = 0 if n.parent is None else n.parent.depth + 1
            stack.extend(n.children.values())

    def restore_root(self) -> None:
        """Put the emulator back in the root's state (what every rollout and probe leaves behind)."""
        assert self.root is not None
        self.ale.restoreState(self.root.state)
        self._at = self.root

    # ------------------------------------------------------------------ structure
    def node(self, parent: Node, action: int) -> Node:
        """The child of ``parent`` for ``action``, created unsimulated if new."""
        c = parent.children.get(action)
        if c is None:
            c = Node(parent, action, parent.depth + 1)
            parent.children[action] = c
        return c

    def mark(self, plans: list[list[int]]) -> None:
        """Insert ``plans`` (unsimulated) and mark where they branch, so those states get cloned once simulated."""
        assert self.root is not None
        for plan in plans:
            n = self.root
            for a in plan:
                n = self.node(n, a)
        stack = [self.root]
        while stack:
            n = stack.pop()
            if len(n.children) > 1:
                n.keep = True
            stack.extend(n.children.values())

    # ------------------------------------------------------------------ simulation
    def _goto(self, node: Node) -> None:
        """Put the emulator in ``node``'s (simulated) state, cloning marked states met on the way."""
        if self._at is node:
            return
        path: list[Node] = []
        n = node
        while n.state is None:
            path.append(n)
            n = n.parent
        self.ale.restoreState(n.state)
        ale, fs, acts = self.ale, self.frame_skip, self.action_set
        for m in reversed(path):  # re-emulate from the nearest ancestor with a state
            A = acts[m.action]
            for _ in range(fs):
                ale.act(A)
            self.steps_emulated += 1
            if m.keep or m.depth <= self.keep_depth:
                m.state = ale.cloneState()
        self._at = node

    def ensure_state(self, plan: list[int]) -> None:
        """Clone the states along ``plan`` (simulated nodes only): the real steps about to be taken, so that
        :meth:`sync` can compare the real state with them."""
        n = self.root
        for a in plan:
            c = n.children.get(a) if n is not None else None
            if c is None or not c.simulated:
                return
            c.keep = True
            if c.state is None:
                self._goto(c)  # the ancestors on the way get their states too (they are marked)
            n = c

    def step(self, parent: Node, action: int, screen: bool = False) -> Node:
        """The simulated child of ``parent`` for ``action`` (emulating it if needed; with the probe's screen)."""
        c = self.node(parent, action)
        self.steps_served += 1
        if c.simulated and (c.screen is not None or not screen):
            return c
        # New, or simulated without the screen the probe now wants (then the step runs again, only for it).
        self._goto(parent)
        ale, fs = self.ale, self.frame_skip
        A = self.action_set[action]
        r = 0
        prev = None
        for i in range(fs):
            r += ale.act(A)
            if screen and i == fs - 2:
                prev = ale.getScreenGrayscale()
        if screen:
            scr = ale.getScreenGrayscale()
            c.screen = np.maximum(scr, prev) if prev is not None else scr
        self.steps_emulated += 1
        if not c.simulated:
            c.reward = r
            c.lives = int(ale.lives())
            c.over = bool(ale.game_over())
            c.ram = ale.getRAM()
            c.simulated = True
        if c.state is None and (c.keep or c.depth <= self.keep_depth):
            c.state = ale.cloneState()
        self._at = c
        return c

    def stats(self) -> dict[str, int]:
        return {"steps_emulated": self.steps_emulated, "steps_served": self.steps_served,
                "roots_kept": self.roots_kept, "roots_new": self.roots_new}
