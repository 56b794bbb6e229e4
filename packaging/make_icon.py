"""Draws packaging/paak-studio.png (256x256): a stylised seated figure on a chair, on a rounded blue square.

Run with the project's venv (Pillow): .venv/bin/python packaging/make_icon.py
"""

from pathlib import Path

from PIL import Image, ImageDraw

SIZE, SCALE = 256, 4  # drawn at 4x and scaled down for smooth edges
OUT = Path(__file__).resolve().parent / "paak-studio.png"


def main() -> None:
    n = SIZE * SCALE
    image = Image.new("RGBA", (n, n), (0, 0, 0, 0))
    draw = ImageDraw.Draw(image)

    def s(*values: float) -> list[float]:
        return [v * SCALE for v in values]

    # background: rounded square with a slight vertical gradient
    mask = Image.new("L", (n, n), 0)
    ImageDraw.Draw(mask).rounded_rectangle(s(8, 8, 248, 248), radius=48 * SCALE, fill=255)
    gradient = Image.new("RGBA", (n, n))
    gd = ImageDraw.Draw(gradient)
    top, bottom = (58, 110, 200), (30, 62, 130)
    for y in range(n):
        t = y / (n - 1)
        gd.line([(0, y), (n, y)], fill=tuple(int(a + (b - a) * t) for a, b in zip(top, bottom, strict=True)) + (255,))
    image.paste(gradient, (0, 0), mask)

    # floor line
    draw.rounded_rectangle(s(40, 206, 216, 214), radius=4 * SCALE, fill=(255, 255, 255, 90))
    # chair (warm orange): seat, back, legs
    chair = (255, 176, 64, 255)
    draw.rounded_rectangle(s(92, 146, 176, 160), radius=5 * SCALE, fill=chair)   # seat
    draw.rounded_rectangle(s(164, 84, 178, 160), radius=5 * SCALE, fill=chair)   # back
    draw.rounded_rectangle(s(96, 156, 108, 206), radius=4 * SCALE, fill=chair)   # front leg
    draw.rounded_rectangle(s(162, 156, 174, 206), radius=4 * SCALE, fill=chair)  # back leg

    # seated figure (white): head, torso, thigh, shin, arm
    body = (255, 255, 255, 255)
    w = 20 * SCALE
    draw.ellipse(s(130, 44, 162, 76), fill=body)                                  # head
    draw.line(s(146, 88, 150, 138), fill=body, width=w, joint="curve")            # torso
    draw.line(s(150, 140, 100, 140), fill=body, width=w, joint="curve")           # thigh
    draw.line(s(100, 140, 92, 196), fill=body, width=w, joint="curve")            # shin
    draw.line(s(146, 98, 118, 122, 104, 116), fill=body, width=14 * SCALE, joint="curve")  # arm
    for x, y, r in ((146, 88, 10), (150, 138, 10), (100, 140, 10), (92, 196, 10), (104, 116, 7)):
        draw.ellipse(s(x - r, y - r, x + r, y + r), fill=body)                    # round joints
    draw.rounded_rectangle(s(78, 192, 104, 204), radius=5 * SCALE, fill=body)     # foot

    # keyframe marks along the bottom (the "active keyframes")
    for i, x in enumerate(range(56, 208, 24)):
        h = 6 if i != 3 else 14
        alpha = 150 if i != 3 else 255
        draw.rounded_rectangle(s(x - 3, 232 - h, x + 3, 232), radius=3 * SCALE, fill=(255, 255, 255, alpha))

    image.resize((SIZE, SIZE), Image.LANCZOS).save(OUT)
    print(OUT)


if __name__ == "__main__":
    main()
