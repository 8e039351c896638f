"""STATUSTEXT chunking: a long text goes out as numbered 50-character chunks sharing one id."""
from etgoa_msgs.mavlink.statustext import statustext


def test_statustext_chunks_long_texts():
    short = statustext(6, "x" * 50, 7)
    assert len(short) == 1 and short[0].id == 0
    long = statustext(6, "y" * 120, 7)
    assert [(m.id, m.chunk_seq, len(m.text)) for m in long] == [(7, 0, 50), (7, 1, 50), (7, 2, 20)]
