"""The instruction tokenizer and the policy network (no data needed)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from craft_ros.catalog import CATALOG, ObjectSet
from craft_ros.errors import ConfigError
from craft_ros.instructions import TEMPLATES, instruction_for
from policies.model import BCPolicy, PolicyConfig, PolicyConfigError, parameter_count
from policies.tokenizer import PAD, PAD_ID, UNK, UNK_ID, Tokenizer, default_vocab, words

torch.set_num_threads(2)


def test_vocab_is_fixed_sorted_and_covers_templates_and_catalog():
    vocab = default_vocab()
    assert vocab[:2] == (PAD, UNK)
    assert list(vocab[2:]) == sorted(set(vocab[2:]))
    assert vocab == default_vocab()
    for obj in CATALOG:
        assert set(words(obj.label)) <= set(vocab), obj.name
    assert {"teddy", "bear", "black", "shell"} <= set(vocab)  # novel objects' words
    assert not any("{" in w for w in vocab)


def test_every_instruction_round_trips_without_unknown_words():
    tok = Tokenizer()
    rng = np.random.default_rng(0)
    for obj in CATALOG:
        for _ in range(2 * len(TEMPLATES)):
            text = instruction_for(obj.name, rng)
            ids = tok.encode(text)
            assert UNK_ID not in ids, text
            assert PAD_ID not in ids
            assert tok.decode(ids) == " ".join(words(text)) == text
    assert tok("Pick up the RED cube!") == tok.encode("pick up the red cube")


def test_unknown_words_map_to_unk_and_batches_pad():
    tok = Tokenizer()
    ids = tok.encode("pick up the golden giraffe")
    assert ids[:3] == tok.encode("pick up the")
    assert ids[3:] == [UNK_ID, UNK_ID]
    assert tok.encode("") == []
    batch = tok.batch(["pick up the red cube", "grab it", ""])
    assert batch.shape == (3, 5)
    assert batch.dtype == torch.int64
    assert batch[1, 2:].tolist() == [PAD_ID] * 3
    assert batch[2].tolist() == [PAD_ID] * 5
    assert tok.batch([""]).shape == (1, 1)
    assert len(tok.encode("the " * 100)) == tok.max_tokens


def test_stored_vocab_restores_the_same_tokenizer_and_bad_ones_are_refused():
    tok = Tokenizer()
    again = Tokenizer(list(tok.vocab))
    assert again == tok
    assert again.encode("move the brown teddy bear to the box") == \
        tok.encode("move the brown teddy bear to the box")
    # A checkpoint's (older, smaller) vocabulary still maps what it knows.
    small = Tokenizer([PAD, UNK, "red", "cube"])
    assert small.encode("pick up the red cube") == [UNK_ID, UNK_ID, UNK_ID, 2, 3]
    with pytest.raises(ConfigError, match="starts with"):
        Tokenizer(["red", PAD, UNK])
    with pytest.raises(ConfigError, match="duplicate"):
        Tokenizer([PAD, UNK, "red", "red"])
    with pytest.raises(ConfigError, match="single lower-case words"):
        Tokenizer([PAD, UNK, "Red Cube"])


def test_policy_output_shapes_and_normalisation():
    cfg = PolicyConfig()
    model = BCPolicy(cfg)
    assert 100_000 < parameter_count(model) < 2_000_000
    tok = Tokenizer()
    b = 3
    table = torch.randint(0, 256, (b, 3, 64, 64), dtype=torch.uint8)
    wrist = torch.randint(0, 256, (b, 3, 64, 64), dtype=torch.uint8)
    proprio = torch.randn(b, 17)
    tokens = tok.batch(["pick up the red cube", "put the blue block into the box", "grab it"])
    out = model(table, wrist, proprio, tokens)
    assert out.shape == (b, cfg.chunk, 7)
    assert torch.isfinite(out).all()
    # Padding does not change the instruction features.
    padded = torch.cat([tokens, torch.zeros(b, 4, dtype=torch.int64)], dim=1)
    assert torch.allclose(model.text_features(padded), model.text_features(tokens))
    model.set_normalisation(torch.zeros(17), torch.ones(17), torch.full((6,), 0.5),
                            torch.full((6,), 2.0))
    phys = model.denormalise(torch.zeros(1, cfg.chunk, 7))
    assert torch.allclose(phys[..., :6], torch.full((1, cfg.chunk, 6), 0.5))
    assert torch.allclose(phys[..., 6], torch.full((1, cfg.chunk), 0.5))
    small = PolicyConfig(image_size=(40, 24), chunk=2, channels=(8, 16), film=False)
    out = BCPolicy(small)(table[:, :, :24, :40], wrist[:, :, :24, :40], proprio, tokens)
    assert out.shape == (b, 2, 7)
    assert PolicyConfig.from_dict(small.to_dict()) == small


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"chunk": 0}, "chunk"),
    ({"image_size": (8, 64)}, "image size"),
    ({"channels": ()}, "conv blocks"),
    ({"head_hidden": 0}, "head_hidden"),
    ({"vocab_size": 1}, "vocab_size"),
])
def test_policy_config_is_validated(kwargs, match):
    with pytest.raises(PolicyConfigError, match=match):
        PolicyConfig(**kwargs)


def test_novel_objects_are_in_the_catalog_vocabulary():
    novel = [o for o in CATALOG if o.object_set is ObjectSet.NOVEL]
    tok = Tokenizer()
    for obj in novel:
        assert UNK_ID not in tok.encode(obj.label)
