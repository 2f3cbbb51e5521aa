// CCR (conventions/paradigms/ccr.py) on the page: the pair plays as one clip, then keys 1-7 (or
// the buttons) rate the second against the first, on the screen every one-clip trial shares.

export { default } from "/static/screens/trial.js";
