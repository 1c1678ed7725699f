// Sortable tables (click a header) and a render check read by the browser test.
(function () {
  function key(text) {
    var m = text.trim().match(/^-?\d+(\.\d+)?/);
    return m ? parseFloat(m[0]) : text.trim().toLowerCase();
  }
  document.querySelectorAll("table.sortable").forEach(function (table) {
    table.querySelectorAll("th").forEach(function (th, col) {
      th.addEventListener("click", function () {
        var asc = th.getAttribute("data-sort") !== "asc";
        table.querySelectorAll("th").forEach(function (h) { h.removeAttribute("data-sort"); });
        th.setAttribute("data-sort", asc ? "asc" : "desc");
        var body = table.tBodies[0];
        var rows = Array.prototype.slice.call(body.rows);
        rows.sort(function (a, b) {
          var x = key(a.cells[col].textContent), y = key(b.cells[col].textContent);
          if (typeof x !== typeof y) { x = String(x); y = String(y); }
          return (x < y ? -1 : x > y ? 1 : 0) * (asc ? 1 : -1);
        });
        rows.forEach(function (r) { body.appendChild(r); });
      });
    });
  });
  var plots = document.querySelectorAll("figure.plot svg");
  var drawn = 0;
  plots.forEach(function (svg) {
    var box = svg.getBoundingClientRect();
    if (box.width > 50 && box.height > 50 && svg.querySelectorAll("path").length > 0) { drawn++; }
  });
  var ranked = document.querySelectorAll("table.ranked tbody tr").length;
  document.documentElement.setAttribute("data-ranked-rows", String(ranked));
  document.documentElement.setAttribute("data-plots-drawn", String(drawn));
})();
