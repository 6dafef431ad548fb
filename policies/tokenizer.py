"""A deterministic word tokenizer over the instruction vocabulary.

The vocabulary is fixed: <pad> (id 0), <unk> (id 1), then every word of the instruction
templates and of the catalog's colours and nouns (seen and novel objects), sorted. A checkpoint
stores its vocabulary, so a policy tokenizes exactly as it was trained; unseen words map to
<unk>.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence

import torch

from craft_ros.catalog import CATALOG
from craft_ros.errors import ConfigError
from craft_ros.instructions import TEMPLATES

PAD = "<pad>"
UNK = "<unk>"
PAD_ID = 0
UNK_ID = 1
MAX_TOKENS = 32  # longer instructions are truncated

_WORD = re.compile(r"[a-z0-9]+")
_FIELD = re.compile(r"\{[^}]*\}")


def words(text: str) -> list[str]:
    """Lower-case alphanumeric words of a text (punctuation and spacing ignored)."""
    return _WORD.findall(text.lower())


def default_vocab() -> tuple[str, ...]:
    """<pad>, <unk>, then the sorted words of the templates and the catalog's colours and
    nouns."""
    found: set[str] = set()
    for template in TEMPLATES:
        found.update(words(_FIELD.sub(" ", template)))
    for obj in CATALOG:
        found.update(words(obj.colour))
        found.update(words(obj.noun))
    return (PAD, UNK, *sorted(found))


class Tokenizer:
    """Words to ids over a fixed vocabulary (callable: text -> ids)."""

    def __init__(self, vocab: Sequence[str] | None = None, max_tokens: int = MAX_TOKENS) -> None:
        vocab = tuple(default_vocab() if vocab is None else vocab)
        if len(vocab) < 2 or vocab[PAD_ID] != PAD or vocab[UNK_ID] != UNK:
            raise ConfigError(f"a vocabulary starts with {PAD!r}, {UNK!r}; got {vocab[:2]!r}")
        if len(set(vocab)) != len(vocab):
            raise ConfigError("vocabulary has duplicate words")
        bad = [w for w in vocab[2:] if words(w) != [w]]
        if bad:
            raise ConfigError(f"vocabulary entries are not single lower-case words: {bad[:5]}")
        if max_tokens < 1:
            raise ConfigError(f"max_tokens must be >= 1, got {max_tokens}")
        self.vocab = vocab
        self.max_tokens = max_tokens
        self._ids = {w: i for i, w in enumerate(vocab)}

    def __len__(self) -> int:
        return len(self.vocab)

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, Tokenizer) and self.vocab == other.vocab
                and self.max_tokens == other.max_tokens)

    def __hash__(self) -> int:
        return hash((self.vocab, self.max_tokens))

    def encode(self, text: str) -> list[int]:
        """Ids of the words of text (unknown words -> UNK_ID), at most max_tokens."""
        return [self._ids.get(w, UNK_ID) for w in words(text)[: self.max_tokens]]

    __call__ = encode

    def decode(self, ids: Iterable[int]) -> str:
        """Words of ids joined by spaces, padding dropped."""
        return " ".join(self.vocab[i] for i in ids if i != PAD_ID)

    def batch(self, texts: Sequence[str]) -> torch.Tensor:
        """(B, L) int64 ids padded with PAD_ID, L = the longest (at least 1)."""
        rows = [self.encode(t) for t in texts]
        out = torch.full((len(rows), max([1, *map(len, rows)])), PAD_ID, dtype=torch.int64)
        for i, r in enumerate(rows):
            out[i, : len(r)] = torch.tensor(r, dtype=torch.int64)
        return out
