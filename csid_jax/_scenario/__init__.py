"""The scenario and the design: `Scenario` (every parameter of the paper's spacecraft;
the base every model's scenario extends), `DesignLayout` (what gamma holds), and their
TOML and JSON files."""
