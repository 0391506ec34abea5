"""Open a `tgm report` page in a real browser and print, as JSON, what it shows.

Usage: report_browser.py PAGE CHROMIUM [SCREENSHOT.png]   (the screenshot: the first 1340×900 px)

Chromium is the system's (Debian's `chromium` package), driven through Playwright; nothing is
downloaded. Every console error or warning, uncaught exception, dialog (an `alert` a hostile name
could open) and request for anything but the page itself is reported as a problem.
"""

import json
import pathlib
import sys

from playwright.sync_api import sync_playwright


def main():
    page_path = pathlib.Path(sys.argv[1]).resolve()
    chromium = sys.argv[2]
    screenshot = sys.argv[3] if len(sys.argv) > 3 else None
    problems = []
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1340, "height": 900})

        def on_console(message):
            if message.type in ("error", "warning"):
                problems.append(f"console {message.type}: {message.text}")

        def on_dialog(dialog):
            problems.append(f"dialog: {dialog.message}")
            dialog.dismiss()

        def on_request(request):
            if request.url != page_path.as_uri():
                problems.append(f"request: {request.url}")

        page.on("console", on_console)
        page.on("pageerror", lambda error: problems.append(f"page error: {error}"))
        page.on("dialog", on_dialog)
        page.on("request", on_request)
        page.goto(page_path.as_uri())
        page.wait_for_load_state("load")

        shown = {
            "problems": problems,
            "title": page.title(),
            "sections": [s.get_attribute("id") for s in page.locator("section").all()],
            "plots": {kind: page.locator(f"figure.plot.{kind}").count()
                      for kind in ("labels", "feature", "timeline", "share", "gaze")},
            "rows": {name: page.locator(f"table.{name} tbody tr").count()
                     for name in ("sessions", "groups", "decisions")},
            # Per labels chart, each bar segment's tooltip ("category, series: value").
            "bars": [[title.text_content() for title in figure.locator("rect.bar > title").all()]
                     for figure in page.locator("figure.plot.labels").all()],
            # A session's timeline: per person row, the frames of each stretch they speak.
            "speaking_frames": [
                [rect.get_attribute("data-frames")
                 for rect in person.locator("rect.speaking").all()]
                for person in page.locator("figure.plot.timeline g.person").all()],
            "timeline_clock": [
                page.locator("figure.plot.timeline svg").first.get_attribute(attribute)
                if page.locator("figure.plot.timeline svg").count() else None
                for attribute in ("data-origin-ns", "data-frame-ns")],
            "decision_labels": [
                [row.get_attribute("data-y-who"), row.get_attribute("data-y-what")]
                for row in page.locator("table.decisions tbody tr").all()],
            "empty_notes": [note.text_content() for note in page.locator(".empty").all()],
            "active_elements": page.locator("img, script, iframe, object, embed").count(),
            "text": page.locator("body").inner_text(),
        }
        if screenshot:
            page.screenshot(path=screenshot)
        browser.close()
    print(json.dumps(shown))


if __name__ == "__main__":
    main()
