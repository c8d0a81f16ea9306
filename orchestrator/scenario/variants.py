"""The robots of the plant sweep axis: the named plant variants and Monte-Carlo draws, the large
draws as lazy sequences that draw a robot when the sweep reaches it."""
from __future__ import annotations

from typing import Sequence

from plant_fmu.variants import iter_monte_carlo_variants, monte_carlo_variants, plant_variants


def plant_axis_variants() -> list[tuple[str, dict]]:
    return [(name, dict(params)) for name, params in plant_variants()]


def monte_carlo_robots(n: int, seed: int) -> list[tuple[str, dict]]:
    return [(name, dict(params)) for name, params in monte_carlo_variants(n, seed)]


class MonteCarloAxis(Sequence):
    """The robots of ``monte_carlo:n:seed`` drawn on demand (plant_fmu.variants.iter_monte_carlo_variants):
    index i is reached by drawing forward from the last one asked for (from the start when going
    back), so a sweep iterating its runs in order draws each robot once per pass; ``part`` picks
    the names (``"names"``) or the parameters (``"values"``). Its names are distinct by construction
    and its values all set the same parameters from the same range (`homogeneous`)."""

    distinct = True
    homogeneous = True

    def __init__(self, n: int, seed: int, part: str):
        self.n, self.seed, self.part = n, seed, part
        self.width = max(4, len(str(n)))
        self._generator = iter_monte_carlo_variants
        self._restart()

    def _restart(self) -> None:
        self._draws = self._generator(self.n, self.seed)
        self._position, self._current = -1, None

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(self.n))]
        if index < 0:
            index += self.n
        if not 0 <= index < self.n:
            raise IndexError(f"robot {index} of monte_carlo:{self.n}:{self.seed}")
        if self.part == "names":
            return f"mc{index + 1:0{self.width}d}"
        if index < self._position:
            self._restart()
        while self._position < index:
            self._current = next(self._draws)
            self._position += 1
        return dict(self._current[1])

    def __getstate__(self):
        return {"n": self.n, "seed": self.seed, "part": self.part}

    def __setstate__(self, state):
        self.__init__(state["n"], state["seed"], state["part"])


class ChainedSequence(Sequence):
    """Sequences one after the other, indexed without copying them (a lazy Monte Carlo part stays lazy)."""

    def __init__(self, parts):
        self.parts = [part for part in parts if len(part)]
        self.distinct = all(getattr(part, "distinct", False) for part in self.parts)
        self.homogeneous = len(self.parts) == 1 and getattr(self.parts[0], "homogeneous", False)

    def __len__(self) -> int:
        return sum(len(part) for part in self.parts)

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        if index < 0:
            index += len(self)
        for part in self.parts:
            if index < len(part):
                return part[index]
            index -= len(part)
        raise IndexError("index out of range")

    def __iter__(self):
        for part in self.parts:
            yield from part


LAZY_MONTE_CARLO_FROM = 10_000  # robots; a larger monte_carlo:N:seed is drawn on demand
