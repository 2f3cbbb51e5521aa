// A/B (conventions/paradigms/ab.py) on the page: one clip, then the answer, on the
// screen every one-clip trial shares (its keys and texts come from the server).

export { default } from "/static/screens/trial.js";
