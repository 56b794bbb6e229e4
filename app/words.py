"""What the application's controls, curves and metrics mean, in plain words: every tooltip and the Help texts."""

from __future__ import annotations

SETTINGS = {
    "method": "How the frames that matter are chosen. active: learned from many clips, the default; geometric: "
              "the frames where the body touches furniture or moves least; uniform: every frame alike.",
    "lambda_s": "Weight of touching the right furniture: higher makes the frames where the body sits, lies or "
                "leans on something count more.",
    "lambda_m": "Weight of moving frames: higher makes frames where the body moves a lot count more.",
    "grid_step": "Spacing of the first positions tried over the floor: smaller finds small seats but takes longer.",
    "seeds": "How many of the best first positions are fine-tuned; each becomes a candidate below.",
    "run": "Place the selected actor, clear of the other placed actors (Ctrl+Return).",
    "cancel": "Stop the search (Escape); the last placement stays.",
    "candidates": "The fine-tuned placements, best (lowest energy) first. Click one to show it. Energy: how badly "
                  "the body fits there (missed contacts, wrong furniture, collisions); lower is better. Move the "
                  "chosen one by hand with Ctrl+drag and Ctrl+wheel in the view, or Alt+arrows and Alt+[ / Alt+], "
                  "then Placement > Refine from Here (Alt+R).",
}

METRICS = {
    "non_collision": "Share of the body that stays out of furniture and walls (1 = never inside).",
    "contact": "Share of frames in which the parts that should touch something (seat, feet, hands) do.",
    "semantic_match": "Whether what they touch is the right kind of furniture (sitting on a seat, not a table).",
    "foot_floor": "Share of standing frames with the feet on the floor, not floating or sunk.",
    "pass_through": "Share of frames in which a limb passes through a thin surface (a chair back, an armrest); "
                    "it should be 0.",
}

CURVES = ("Weight of each frame of the selected actor's clip: how much it counts in the search.\n"
          "in use: the weights the search uses (yours, after edits).\n"
          "K_g (geometric): frames with contact or little motion.\n"
          "K̂_g (network): the learned estimate of K_g.\n"
          "W_d (diversity): frames unlike the others.\n"
          "K_a (active): the learned keyframe weights, the default method.\n"
          "Click a frame to pin it, drag a weight, shift-drag a range and press Delete to zero it.")

VIEW_OPTIONS = {
    "colour_by_class": "Colour the furniture by its kind (chair, sofa, bed, table...): Help > Class Colours.",
    "show_contacts": "Dots where the body is expected to touch something, coloured by the furniture it expects.",
    "show_candidates": "Discs with arrows at the candidate placements; the chosen one orange.",
    "cutaway_walls": "Hide walls between the camera and the body, so it is never behind one.",
}

ACTORS = {
    "add": "Add a clip as a new actor (Ctrl+L); drag and drop a file on the window does the same.",
    "duplicate": "A copy of the selected actor: its clip, settings and weights, not its placement (Ctrl+D).",
    "remove": "Remove the selected actor (Ctrl+Z brings it back).",
    "start": "The scene frame at which the selected actor's clip starts; before it the actor holds its first pose.",
    "place_all": "Place every unlocked actor in turn, lying and sitting ones first, each clear of the others.",
    "table": "The actors in the scene: double-click a name to rename it; a locked actor keeps its place in Place all.",
}

AIM = {
    "place_here": "Place the selected actor on the furniture picked in the view (click it) and around it, the rest "
                  "of the room left out (P).",
    "exclude": "Keep every actor out of the picked furniture and 10 cm around it from the next placement on (X); "
               "Ctrl+Shift+drag on the floor keeps a rectangle clear instead.",
    "clear_exclusions": "Allow the excluded areas (red outlines) again.",
    "set_class": "Correct the class read from the picked furniture's name or shape (Ctrl+Z undoes it); kept in the "
                 "project, and in the scene's labels sidecar with File > Write Labels Sidecar.",
    "sidecar": "Write the class corrections into the scene's labels sidecar (<scene>.labels.json), so that every "
               "later reading of the scene, on the command line too, has them.",
}

VIDEO = {
    "turntable": "A looping GIF or PNG of the view turning once around what it looks at, for a review.",
    "playback": "A GIF or PNG of the whole timeline played from the view's camera, for a review.",
}

USDZ = ("The room with everyone animated as USDZ, for Apple's AR Quick Look, Reality Composer Pro and visionOS "
        "(a name ending in .usda writes readable text instead)")

# The view's mouse, for Help > Keyboard Shortcuts: (what, how).
MOUSE = (
    ("Orbit / pan / zoom", "left drag / right or shift drag / wheel"),
    ("Pick a piece of furniture (its name shows over it)", "click it"),
    ("Place here, exclude it", "right-click it"),
    ("Move the placed body along the floor", "Ctrl+drag"),
    ("Turn the placed body", "Ctrl+wheel"),
    ("Keep a floor area clear", "Ctrl+Shift+drag"),
    ("Pin a frame / zero a range", "click the curves / shift-drag, Delete"),
)

GUIDE = """<h3>PAAK Studio in five steps</h3>
<ol>
<li><b>Open a room</b>: File &gt; Open Scene (a .glb, .gltf, .ply or .obj), or drop it on the window.</li>
<li><b>Add people</b>: File &gt; Add Clip (motion capture as .npz or .bvh). Each clip is an actor with its own
colour; it stands in the middle of the room until placed.</li>
<li><b>Place</b>: Run places the selected actor where its clip fits the furniture (sitting on a seat, lying on
a bed, hands on a table) without going through anything. Place all places everyone, each clear of the
others.</li>
<li><b>Check</b>: play the timeline (Space), orbit the view (drag), pick another candidate from the list.
A red warning under Metrics means a limb goes through furniture somewhere.</li>
<li><b>Export</b>: File &gt; Export GLB writes the room with everyone animated, for Blender, three.js or a
game engine; File &gt; Export USDZ the same for Apple's AR Quick Look and Reality Composer Pro; File &gt; Save
Project keeps your work.</li>
</ol>
<p>If a placement is not right: pin the frames that matter (click them on the curves), change the method, or
Run again. To aim, click a piece of furniture and right-click &gt; Place Here; to keep a walkway clear,
Ctrl+Shift+drag a rectangle on the floor (or right-click furniture &gt; Exclude). Move the body by hand with
Ctrl+drag and Ctrl+wheel (or Alt+arrows), then Alt+R refines it from there. Ctrl+Z undoes any edit.</p>
<p>The view: left drag orbits, right or shift drag pans, the wheel zooms, F fits the scene, B frames the
selected actor.</p>"""

TOUCH_UP = {
    "toggle": "Adjust the selected actor's motion to the furniture it is placed on: the hips onto the seat or bed, "
              "the hands onto the table, planted feet kept still on the floor (small root moves and leg or arm "
              "bends, at most 15 cm and 30 degrees). The placement itself does not move; undo with Ctrl+Z. Saved in "
              "the project; exports carry the touched-up motion.",
    "compare": "Draw the rigid placement (the motion as recorded) as a see-through ghost beside each touched-up "
               "body, to compare.",
    "report": "What the touch-up changed (or why it left the motion as placed) and the metrics before and after it.",
}
