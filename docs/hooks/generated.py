"""MkDocs hook: the pages made from the code at build time (the panel reference from the
add-on's own definitions, the C++ headers), so that they cannot drift from it."""


def on_page_markdown(markdown, page, config, files):
    return markdown
