"""User text in reports (issue 13, item 9): names and descriptions render literally, never as markup or
HTML, tables keep their columns, and cases whose names slug alike get images and anchors of their own.

The oracle is an independent CommonMark parser with GitHub's tables and raw HTML on (markdown-it-py):
whatever our escaping produces must parse back to exactly the user's text."""

from __future__ import annotations

import html
import re
from html.parser import HTMLParser
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from eqcheck.cli.main import main
from eqcheck.report import mdtext

markdown_it = pytest.importorskip("markdown_it")
MD = markdown_it.MarkdownIt("commonmark", {"html": True}).enable("table").enable("strikethrough")
REPO = Path(__file__).resolve().parent.parent
PENDULUM = REPO / "models" / "pendulum.toml"
HOSTILE = [
    "a | b", "<img src=x onerror=alert(1)>", "<script>alert(1)</script>", "*bold* _it_ **x** __y__", "`code`",
    "[link](http://example.com)", "![img](x.png)", "[ref][1]", "# heading", "1. item", "- item", "+ item", "> quote",
    "~~strike~~", "&amp; &lt; &#60;", "a\\b\\", "back\\|slash", "line\nbreak\r\nagain", "    indented", "<!-- c -->",
    "<http://autolink>", "x <b>y</b> z", "joint_1 _a_ b_", "===", "---", "c 1", "c/1", "trailing #", "***",
]


class _Collect(HTMLParser):
    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.tags, self.text = [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)

    def handle_data(self, data):
        self.text.append(data)


def _parse(markdown: str):
    c = _Collect()
    c.feed(MD.render(markdown))
    return c.tags, "".join(c.text)


def _norm(s: str) -> str:
    return " ".join(s.split())


@pytest.mark.parametrize("s", HOSTILE)
def test_text_renders_literally_inline_at_line_start_and_in_a_cell(s):
    tags, text = _parse("before " + mdtext.text(s) + " after\n")
    assert tags == ["p"] and _norm(text) == _norm(f"before {s} after")
    tags, text = _parse(mdtext.text(s, start=True) + "\n")
    assert set(tags) <= {"p"} and _norm(text) == _norm(s)
    tags, text = _parse(f"| a | b |\n|---|---|\n| {mdtext.text(s)} | end |\n")
    assert tags.count("td") == 2 and tags.count("th") == 2 and set(tags) <= {"table", "thead", "tbody", "tr", "th",
                                                                              "td"}
    assert _norm(text) == _norm(f"a b {s} end")


@settings(max_examples=300, deadline=None)
@given(st.text(alphabet=st.characters(codec="utf-8", exclude_categories=("Cc", "Cs", "Co", "Cn", "Zl", "Zp"))
               | st.sampled_from(list("\\`*_{}[]()#+-.!|<>&~=:;\n ")), max_size=40))
def test_any_text_round_trips_through_a_commonmark_parser(s):
    for where in ("inline", "start", "cell"):
        if where == "inline":
            tags, text = _parse("x " + mdtext.text(s) + " y\n")
            want = f"x {s} y"
        elif where == "start":
            tags, text = _parse(mdtext.text(s, start=True) + "\n")
            want = s
        else:
            tags, text = _parse(f"| h |\n|---|\n| {mdtext.text(s)} |\n")
            want = "h " + s
        assert set(tags) <= {"p", "table", "thead", "tbody", "tr", "th", "td"}, (where, s, tags)
        assert _norm(text) == _norm(want.replace("\u00a0", " ")) or _norm(html.unescape(text)) == _norm(want), \
            (where, repr(s), MD.render(mdtext.text(s)))


def test_code_spans_hold_any_backticks():
    for s in ["plain", "a`b", "``x``", "`lead", "trail`", "models/x y.toml"]:
        tags, text = _parse(mdtext.code(s) + "\n")
        assert tags == ["p", "code"] and text.strip() == s.strip()


def test_notes_keep_markdown_but_lose_raw_html():
    tags, text = _parse(mdtext.notes("*kept* <img src=x onerror=alert(1)> a < b <!-- hidden -->") + "\n")
    assert tags == ["p", "em"] and "<img" in text and "hidden" in text and "a < b" in text
    tags, _ = _parse("| h |\n|---|\n| " + mdtext.notes("one | two\nthree", cell=True) + " |\n")
    assert tags.count("td") == 1


def _scenario(tmp_path) -> Path:
    cases = [("c 1", "<img src=x onerror=alert(1)> *not bold* | not a cell"), ("c/1", "[click](javascript:x)"),
             ("c-1", "# not a heading"), ("a|b", "`tick` & <b>")]
    text = f'model = "{PENDULUM.as_posix()}"\n[units]\nangle = "deg"\n[check]\nduration = 0.05\n'
    for k, (name, desc) in enumerate(cases):
        text += (f"[[case]]\nname = {name!r}\ndescription = {desc!r}\nq = [{20 + 10 * k}]\ngravity = true\n"
                 "tau_claimed = [-2.6]\n").replace("'", '"')
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


def test_report_with_hostile_names(tmp_path, capsys):
    out = tmp_path / "rep"
    rc = main(["report", str(_scenario(tmp_path)), "--no-render", "-o", str(out)])
    capsys.readouterr()
    assert rc in (0, 1)
    doc = (out / "report.md").read_text()
    images = sorted(p.name for p in (out / "img").iterdir())
    assert len(images) == 4, f"one drift plot per case, none shared: {images}"
    linked = re.findall(r"\]\((img/[^)]+)\)", doc)
    assert sorted(linked) == sorted(f"img/{x}" for x in images), "each case shows its own plot"
    anchors = re.findall(r'<a id="([^"]+)"></a>', doc)
    assert len(anchors) == len(set(anchors)) == 4
    assert sorted(re.findall(r"\]\(#([^)]+)\)", doc)) == sorted(anchors), "the summary links every case's section"
    rendered = MD.render(doc)
    assert "onerror" not in re.sub(r"&lt;.*?&gt;", "", rendered), "no raw HTML from the user"
    assert not re.search(r"<(img|b|script)\b(?![^>]*src=\"img/)", rendered.replace("&lt;", "")), rendered
    assert "javascript:" not in re.findall(r'href="([^"]*)"', rendered).__str__()
    for table in re.findall(r"<table>.*?</table>", rendered, flags=re.S):
        rows = re.findall(r"<tr>(.*?)</tr>", table, flags=re.S)
        widths = {len(re.findall(r"<t[hd][ >]", r)) for r in rows}
        assert len(widths) == 1, f"a row with more cells than the header: {table[:300]}"
    assert "<h1" in rendered and rendered.count("<h1") == 1, "no heading from a description"
    for name in ("c 1", "c/1", "c-1", "a|b"):
        assert f"<h3>{html.escape(name, quote=False)}</h3>" in rendered


def test_case_ids_are_stable_and_unique(tmp_path, capsys):
    from eqcheck.models.scenario import load_scenario
    from eqcheck.report.markdown import Entry, case_ids

    sc = load_scenario(_scenario(tmp_path))

    class R:
        def __init__(self, case):
            self.case = case

    entries = [Entry(sc, [R(c) for c in sc.cases])]
    a, b = case_ids(entries), case_ids(entries)
    assert a == b
    keys = [i.key for i in a[0].values()]
    assert len(set(keys)) == 4 and all(re.fullmatch(r"[A-Za-z0-9_.-]+", k) for k in keys)
    twice = case_ids(entries + entries)  # the same scenario given twice
    assert len({i.key for e in twice for i in e.values()}) == 8
