// The page's elements by id, its status line, and the debounce the forms' input handlers use.

export const $ = (id) => document.getElementById(id);

export function status(text) { $("status").textContent = text; }

export function debounce(fn, ms) {
  let h;
  return (...a) => { clearTimeout(h); h = setTimeout(() => fn(...a), ms); };
}
