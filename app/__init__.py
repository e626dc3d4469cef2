"""DRiVE Studio, the desktop app (imgui-bundle + moderngl). Entry point: app.main:main."""
