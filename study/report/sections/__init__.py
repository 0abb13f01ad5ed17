"""The report's sections, one module each: ``write(doc, report)`` appends the section to
the :class:`~study.report.document.Doc` from the :class:`~study.report.document.Report`
context, drawing its own figures; ``study.report.build.SECTIONS`` gives their order."""
