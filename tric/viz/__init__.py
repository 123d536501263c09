"""Pictures: matplotlib figures, glTF scenes, the browser viewer."""
