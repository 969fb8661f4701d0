// Small helpers shared by the dashboard's modules: an element by id, building elements (data
// reaches the page only through textContent), setting text only when it changed, number formats.

export const $ = (id) => document.getElementById(id);

export function el(tag, props, ...children) {
  const node = document.createElement(tag);
  if (props) {
    for (const [k, v] of Object.entries(props)) {
      if (v === undefined || v === null) continue;
      if (k === 'class') node.className = v;
      else if (k === 'text') node.textContent = v;
      else if (k === 'dataset') Object.assign(node.dataset, v);
      else if (k.startsWith('on')) node.addEventListener(k.slice(2), v);
      else if (k in node && typeof v !== 'string') node[k] = v;
      else node.setAttribute(k, v);
    }
  }
  for (const c of children) if (c !== null && c !== undefined) node.append(c);
  return node;
}

// Sets text only when it changed (the live view rewrites the page four times a second).
export function setText(node, text) {
  const s = String(text);
  if (node.textContent !== s) node.textContent = s;
}

export const num = (v) => typeof v === 'number' && Number.isFinite(v);
export const fmt = (v, digits = 1) => (num(v) ? v.toFixed(digits) : '–');
export const usd = (v) => (num(v) ? '$' + v.toFixed(2) : '–');
export function clock(seconds) {
  if (!num(seconds)) return '–';
  const s = Math.max(0, Math.floor(seconds));
  const h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60), r = s % 60;
  const mm = h ? String(m).padStart(2, '0') : String(m);
  return (h ? h + ':' : '') + mm + ':' + String(r).padStart(2, '0');
}
export function metricDigits(key) { return key === 'input_rate_per_min' ? 0 : key === 'positional_error_m' ? 2 : 1; }
