"""Voice to action: speech recognition, intents and task plans, execution with a safety monitor (issue 27)."""
