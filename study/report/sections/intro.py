"""The page's title and the paragraph saying what was run and which commands made it."""

from __future__ import annotations

from study.report.document import Doc, Report


def write(doc: Doc, report: Report) -> None:
    """The title, then the preset's scenes, settings, renders and elevations."""
    df, name = report.df, report.preset.name
    others = [f"{len(d)} {what}" for d, what in (
        (report.df_volume, "with the height volume's sides drawn"),
        (report.df_curved, "of curved scenes")) if d is not None and len(d)]
    doc.h(1, "How many steps does parallax occlusion mapping need?")
    doc.p(f"Preset `{name}`: {df['scene'].nunique()} patch scenes, "
          f"{df.groupby(['scene', 'view', 'light'], dropna=False).ngroups} settings "
          f"(scene x view x light), {len(df)} renders of the flat quad"
          + "".join(f", {o}" for o in others) + ", view elevations "
          f"{', '.join(f'{e:g}' for e in sorted(df['elevation'].unique(), reverse=True))} deg. "
          "Every render is compared per pixel with a Mitsuba 3 ray trace of the same "
          "heightfield displaced into a mesh by pymeshlab, from the same camera. "
          f"Made by `pom-study run --preset {name}`; this page by `{report.command}`.")
