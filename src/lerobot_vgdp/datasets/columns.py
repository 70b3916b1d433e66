"""The tabular columns of a LeRobotDataset held as tensors, in front of its Hugging Face dataset.

LeRobot 0.6.1 reads a training sample's delta windows with one ``hf_dataset[key][indices]`` query per key; each
builds a ``datasets`` object and deep-copies its features, ~6 ms a sample for the study's datasets (0.2 s of a
batch of 32). :class:`InMemoryColumns` answers the same queries from tensors made once by the dataset's own
formatting (LeRobot's ``hf_transform_to_torch``), so the values, dtypes and shapes are the ones the Hugging Face
dataset returns; every other attribute and query goes to the Hugging Face dataset itself.

Datasets with image columns (frames stored in the parquet files) keep the plain Hugging Face dataset: holding their
decoded images would cost the memory the format exists to save.
"""

import logging
from typing import Any

import datasets
import numpy as np
import torch

_CONVERSION_CHUNK = 8192
# Columns larger than this stay on disk behind the Hugging Face dataset.
MAX_IN_MEMORY_BYTES = 2 << 30

logger = logging.getLogger(__name__)


class _Column:
    """One column: ``values`` stacked (or a list when the rows differ in shape or are not tensors)."""

    def __init__(self, values: torch.Tensor | list):
        self.values = values

    def __len__(self) -> int:
        return len(self.values)

    def row(self, index: int) -> Any:
        value = self.values[index]
        return value.clone() if isinstance(value, torch.Tensor) else value  # callers may modify what they get

    def __getitem__(self, index: int | list[int]) -> Any:
        if isinstance(index, list):
            return [self.row(i) for i in index]
        return self.row(index)

    def __iter__(self):
        return (self.row(i) for i in range(len(self.values)))

    def __array__(self, dtype=None, copy=None):
        values = self.values.numpy() if isinstance(self.values, torch.Tensor) else np.asarray(self.values)
        return values if dtype is None else values.astype(dtype)


def _is_row_index(index: Any) -> bool:
    return isinstance(index, int | np.integer) and not isinstance(index, bool)


def _stack(rows: list) -> torch.Tensor | list:
    if rows and all(isinstance(r, torch.Tensor) for r in rows) and len({(r.shape, r.dtype) for r in rows}) == 1:
        return torch.stack(rows)
    return rows


class InMemoryColumns:
    """A Hugging Face dataset's rows served from tensors for ``[int]``, ``[list[int]]`` and ``[column]`` queries.

    Args:
        hf_dataset: The dataset LeRobot loaded (with its torch transform set).
    """

    def __init__(self, hf_dataset: datasets.Dataset):
        self.hf_dataset = hf_dataset
        self._columns: dict[str, _Column] | None = None

    @staticmethod
    def suits(hf_dataset: datasets.Dataset) -> bool:
        """Whether the dataset's columns are worth holding: no image column and a bounded size."""
        if any(isinstance(feature, datasets.Image) for feature in hf_dataset.features.values()):
            return False
        return hf_dataset.data.nbytes <= MAX_IN_MEMORY_BYTES

    @property
    def columns(self) -> dict[str, _Column]:
        """Built at the first row query (a dataset only opened for its metadata never pays for it)."""
        if self._columns is None:
            gathered: dict[str, list] = {}
            for start in range(0, len(self.hf_dataset), _CONVERSION_CHUNK):
                chunk = self.hf_dataset[start : start + _CONVERSION_CHUNK]
                for key, values in chunk.items():
                    gathered.setdefault(key, []).extend(values)
            self._columns = {key: _Column(_stack(values)) for key, values in gathered.items()}
        return self._columns

    def __len__(self) -> int:
        return len(self.hf_dataset)

    def __iter__(self):
        return iter(self.hf_dataset)

    def __getitem__(self, index):
        if isinstance(index, str):
            return self.columns[index]
        if _is_row_index(index):
            return {key: column.row(int(index)) for key, column in self.columns.items()}
        if isinstance(index, list) and all(_is_row_index(i) for i in index):
            return {key: column[[int(i) for i in index]] for key, column in self.columns.items()}
        return self.hf_dataset[index]

    def __getattr__(self, name: str) -> Any:
        if name in ("hf_dataset", "_columns"):  # not yet set while unpickling
            raise AttributeError(name)
        return getattr(self.hf_dataset, name)

    def __getstate__(self) -> dict:
        return {"hf_dataset": self.hf_dataset, "_columns": self._columns}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
