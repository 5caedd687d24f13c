// The training-curve figure as data (no DOM here, so it runs under node too): from the answer of
// GET /v1/campaigns/{id}/monitor/curves to the series, best-epoch marks and y scale lineChart draws.

export const TRAIN_COLOUR = "#333";
export const HELD_OUT_COLOUR = "#b07400";  // neither the safe blue nor the unsafe red

// a round upper end for the y axis: 1, 2 or 5 times a power of ten
export function niceMax(y) {
  if (!(y > 0)) return 1;
  const p = 10 ** Math.floor(Math.log10(y));
  return [1, 2, 5, 10].map((f) => f * p).find((v) => v >= y);
}

// null when the monitor has no curves (trained before they were recorded)
export function trainingView(c) {
  if (!c.members.length) return null;
  const series = [], marks = [];
  const several = c.members.length > 1;
  c.members.forEach((m, i) => {
    const tag = several ? ` (member ${i})` : "";
    const points = (ys) => ys.map((v, e) => [e + 1, v]).filter((p) => typeof p[1] === "number");
    series.push({ name: `training loss${tag}`, colour: TRAIN_COLOUR, points: points(m.train_loss) });
    if (m.holdout_loss.length) {
      series.push({ name: `held-out loss${tag}`, colour: HELD_OUT_COLOUR, dash: "5 3", points: points(m.holdout_loss) });
    }
    if (m.best_epoch > 0) marks.push({ x: m.best_epoch, y: m.best_holdout_loss, label: `best epoch ${m.best_epoch}${tag}` });
  });
  const top = Math.max(...series.flatMap((s) => s.points.map((p) => p[1])));
  const summary = c.members.map((m, i) => `${several ? `member ${i}: ` : ""}${m.epochs} epochs, ` +
    (m.best_epoch > 0 ? `best epoch ${m.best_epoch}` : "no held-out split (no early stopping)")).join("; ");
  return { series, marks, yMax: niceMax(top), summary: `monitor of iteration ${c.iteration}: ${summary}` };
}
