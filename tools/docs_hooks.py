"""MkDocs hooks of the documentation site (mkdocs.yml: ``hooks``): formulas as MathML.

Every formula is converted to MathML when the site is built (``latex2mathml``), and the
browser draws it itself: no MathJax, no fonts or scripts to fetch, nothing to typeset
when a page opens.

- Markdown pages: ``pymdownx.arithmatex`` (generic mode) marks ``$...$`` and ``$$...$$`` as
  ``<span class="arithmatex">\\(...\\)</span>`` and ``<div class="arithmatex">\\[...\\]</div>``;
  each becomes ``<math>``. A ``\\tag{n}`` becomes the equation's number at the right.
- Notebook pages (mkdocs-jupyter): the Markdown cells and LaTeX outputs keep ``$...$`` and
  ``$$...$$`` as text; they are converted the same way, outside code, and the MathJax
  script the notebook template adds is removed.

A formula the converter cannot read is a warning (the strict build fails on it), naming the
page and the formula. A developer tool of the source repository, not part of the wheel.
"""

from __future__ import annotations

import html
import logging
import re

log = logging.getLogger("mkdocs.servogen.math")

ARITHMATEX = re.compile(
    r'<(?P<tag>span|div) class="arithmatex">\s*(?:\\\((?P<inline>.*?)\\\)|\\\[(?P<block>.*?)\\\])\s*</(?P=tag)>',
    re.S)
TAG = re.compile(r"\\tag\*?\{([^{}]*)\}")
# Notebook text: $$...$$ first, then $...$ (not a price: no space inside the dollars, no
# digit right after the closing one).
DISPLAY = re.compile(r"\$\$(.+?)\$\$", re.S)
INLINE = re.compile(r"(?<![\\$\w])\$(?=\S)([^$]+?)(?<=[^\s\\])\$(?![\w$])")
SKIP = re.compile(r"<(pre|code|script|style|textarea)\b.*?</\1>", re.S | re.I)
NO_MATHJAX = "servogen-no-mathjax.js"  # mkdocs.yml: mkdocs-jupyter's custom_mathjax_url
# latex2mathml writes a sized delimiter's name (\big\{) literally: the characters instead
DELIMITERS = {"\\{": "{", "\\}": "}", "\\lbrace": "{", "\\rbrace": "}", "\\langle": "\u27e8",
              "\\rangle": "\u27e9", "\\|": "\u2016", "\\Vert": "\u2016", "\\lVert": "\u2016",
              "\\rVert": "\u2016", "\\vert": "|", "\\lvert": "|", "\\rvert": "|"}
LITERAL = re.compile(r">(\\[A-Za-z]+|\\[{}|])<")


def to_mathml(tex: str, display: bool, where: str) -> str:
    """The MathML of one formula (``display``: a block), or the TeX as code if it cannot be read.

    Parameters
    ----------
    tex : str
        The formula, without its delimiters, HTML entities already decoded.
    display : bool
        A display formula (a block, numbered by ``\\tag``) rather than inline.
    where : str
        The page, for the warning.

    Returns
    -------
    str
        HTML: a ``<math>`` element (in a ``div.math-display`` for a block).
    """
    from latex2mathml.converter import convert

    number = None
    m = TAG.search(tex)
    if m:
        number, tex = m.group(1), TAG.sub("", tex)
    try:
        mathml = convert(tex.strip(), display="block" if display else "inline")
    except Exception as e:  # noqa: BLE001 - any converter failure is the formula's problem
        log.warning("%s: formula not converted to MathML (%s): %s", where, type(e).__name__,
                    tex.strip()[:120])
        return f"<code>{html.escape(tex)}</code>"
    mathml = LITERAL.sub(lambda m: ">" + DELIMITERS.get(m.group(1), m.group(1)) + "<", mathml)
    left = LITERAL.search(mathml)
    if left:
        log.warning("%s: formula has a command MathML shows literally (%s): %s", where,
                    left.group(1), tex.strip()[:120])
    if not display:
        return mathml
    tag = f'<span class="math-tag">({html.escape(number)})</span>' if number else ""
    return f'<div class="math-display">{mathml}{tag}</div>'


def _arithmatex(text: str, where: str) -> str:
    def one(m):
        inline = m.group("inline")
        tex = html.unescape(inline if inline is not None else m.group("block"))
        return to_mathml(tex, display=inline is None, where=where)

    return ARITHMATEX.sub(one, text)


def _dollars(text: str, where: str) -> str:
    """``$$...$$`` and ``$...$`` in HTML text, outside code, preformatted text and scripts."""
    out, pos = [], 0
    for m in SKIP.finditer(text):
        out.append(_dollars_plain(text[pos:m.start()], where))
        out.append(m.group(0))
        pos = m.end()
    out.append(_dollars_plain(text[pos:], where))
    return "".join(out)


def _dollars_plain(text: str, where: str) -> str:
    text = DISPLAY.sub(lambda m: to_mathml(html.unescape(m.group(1)), True, where), text)
    # inline math only in text between tags (a tag's attribute holds no formula)
    parts = re.split(r"(<[^>]*>)", text)
    for i in range(0, len(parts), 2):
        if "$" in parts[i]:
            parts[i] = INLINE.sub(lambda m: to_mathml(html.unescape(m.group(1)), False, where), parts[i])
    return "".join(parts)


def _is_notebook(page) -> bool:
    return page.file.src_uri.endswith(".ipynb")


def on_page_content(html_text, page, **kwargs):
    """MkDocs hook: convert the page's formulas to MathML.

    Parameters
    ----------
    html_text : str
        The page's rendered content.
    page : mkdocs.structure.pages.Page
        The page.
    **kwargs
        MkDocs' other hook arguments (unused).

    Returns
    -------
    str
        The content with MathML in place of the TeX.
    """
    where = page.file.src_uri
    if _is_notebook(page):
        return _dollars(html_text, where)
    return _arithmatex(html_text, where)


def on_post_page(output, page, **kwargs):
    """MkDocs hook: drop the MathJax script of a notebook page (its formulas are MathML).

    Parameters
    ----------
    output : str
        The page's whole HTML.
    page : mkdocs.structure.pages.Page
        The page.
    **kwargs
        MkDocs' other hook arguments (unused).

    Returns
    -------
    str
        The HTML without the script.
    """
    if not _is_notebook(page):
        return output
    output = re.sub(r'<script src="[^"]*' + re.escape(NO_MATHJAX) + r'[^"]*">\s*</script>', "", output)
    return re.sub(r'<script type="text/x-mathjax-config">.*?</script>', "", output, flags=re.S)
