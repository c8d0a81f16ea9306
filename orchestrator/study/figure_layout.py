"""Layout defects of a drawn matplotlib figure: text outside the canvas, texts that overlap.

`text_defects(figure)` draws ``figure`` with its own renderer and checks the bounding box of every
visible, non-empty text (titles, labels, tick labels, legend entries, annotations): each must lie
inside the canvas, and no two may overlap. The report's figures are checked by a test that draws every
one of them (issue 17 item 6); a defect names the figure, the texts and where they are.
"""
from __future__ import annotations

__all__ = ["text_defects"]

#: Pixels of slack (antialiasing and the renderer's rounding of glyph extents).
SLACK_PX = 1.0


def _drawn_texts(figure):
    """(the texts the figure actually draws, the renderer): matplotlib keeps tick labels of ticks
    outside the view as visible Text objects that are never drawn, so record which texts draw.
    (Hooking the renderer's draw_text instead misses multi-line texts, drawn line by line without
    their artist.) Not thread-safe: `Text.draw` is patched while the figure draws."""
    from matplotlib.text import Text

    figure.canvas.draw()
    renderer = figure.canvas.get_renderer()
    drawn: dict[int, object] = {}
    original = Text.draw

    def record(self, *args, **kwargs):
        if self.get_visible() and self.get_text().strip():
            drawn[id(self)] = self
        return original(self, *args, **kwargs)

    Text.draw = record
    try:
        figure.draw(renderer)
    finally:
        Text.draw = original
    return list(drawn.values()), renderer


def text_defects(figure, name: str = "figure") -> list[str]:
    """Every text of ``figure`` that leaves the canvas or overlaps another text (empty: no defect)."""
    texts, renderer = _drawn_texts(figure)
    width, height = figure.canvas.get_width_height()
    boxes = []
    for text in texts:
        box = text.get_window_extent(renderer)
        if box.width <= 0 or box.height <= 0:
            continue
        boxes.append((text, box))
    defects = []
    for text, box in boxes:
        if box.x0 < -SLACK_PX or box.y0 < -SLACK_PX or box.x1 > width + SLACK_PX or box.y1 > height + SLACK_PX:
            defects.append(f"{name}: text {text.get_text()!r} leaves the {width}x{height} canvas "
                           f"(box x {box.x0:.0f}..{box.x1:.0f}, y {box.y0:.0f}..{box.y1:.0f})")
    for i, (a, box_a) in enumerate(boxes):
        for b, box_b in boxes[i + 1:]:
            overlap_x = min(box_a.x1, box_b.x1) - max(box_a.x0, box_b.x0)
            overlap_y = min(box_a.y1, box_b.y1) - max(box_a.y0, box_b.y0)
            if overlap_x > SLACK_PX and overlap_y > SLACK_PX:
                defects.append(f"{name}: texts {a.get_text()!r} and {b.get_text()!r} overlap "
                               f"({overlap_x:.0f} x {overlap_y:.0f} px)")
    return defects
