// Injected into a copy of a tailbeat report by tests/report-check/run.sh; runs
// in headless Chromium and writes its verdict into the page as plain lines
// ("key value") in a pre element with id tb-verdict, read back with --dump-dom.
(function () {
  var out = [], details = [];
  function put(k, v) { out.push(k + ' ' + v); }
  function skipped(n) {
    for (var e = n.parentNode; e && e !== document.body; e = e.parentNode) {
      var t = e.nodeName.toLowerCase();
      if (t === 'pre' || t === 'code' || t === 'script' || t === 'style' || t === 'svg' || e.id === 'tb-verdict') return true;
    }
    return false;
  }
  // 1. no NaN / nan / inf anywhere in the text (the JSON dump included)
  var all = '', prose = [];
  var w = document.createTreeWalker(document.body, NodeFilter.SHOW_TEXT, null);
  for (var n = w.nextNode(); n; n = w.nextNode()) {
    var p = n.parentNode.nodeName.toLowerCase();
    if (p === 'script' || p === 'style') continue;
    all += n.nodeValue + '\n';
    if (!skipped(n)) prose.push(n.nodeValue);
  }
  var bad = all.match(/\b(NaN|nan|-?inf|Infinity)\b/g) || [];
  put('nan', bad.length);
  if (bad.length) details.push('nan: ' + bad.slice(0, 5).join(', '));
  // 2. no number in prose with more than 4 significant digits ("value ± SE"
  // is exempt: its digits follow the SE, checked in 9)
  var sig = 0, re = /(^|[^\w.\-])(-?\d+(\.\d+)?)(?![\w.])/g, PM = /(-?\d+(?:\.\d+)?) \u00b1 (\d+(?:\.\d+)?)/g;
  prose.forEach(function (t) {
    var m;
    t = t.replace(PM, ' ');
    while ((m = re.exec(t))) {
      var s = m[2].replace('-', ''), d = s.indexOf('.') >= 0 ? s.replace('.', '').replace(/^0+/, '') : s.replace(/^0+/, '').replace(/0+$/, '');
      if (d.length > 4) { sig++; if (details.length < 20) details.push('digits: ' + m[2] + ' in "' + t.slice(0, 80) + '"'); }
    }
  });
  put('sig_violations', sig);
  // 3. nothing wider than the page
  var W = document.documentElement.clientWidth, over = 0;
  document.querySelectorAll('body *').forEach(function (e) {
    var r = e.getBoundingClientRect();
    if (r.width > 0 && r.right > W + 1) { over++; if (details.length < 20) details.push('overflow: <' + e.nodeName + '> right ' + Math.round(r.right) + ' > ' + W); }
  });
  put('overflow', over + (document.documentElement.scrollWidth > W + 1 ? 1 : 0));
  // 4. every svg has text labels, and no two overlap
  var svgs = document.querySelectorAll('svg'), notext = 0, overlaps = 0;
  svgs.forEach(function (s, si) {
    var ts = s.querySelectorAll('text'), boxes = [];
    if (!ts.length) notext++;
    ts.forEach(function (t) {
      var r = t.getBoundingClientRect();
      if (r.width > 0 && r.height > 0) boxes.push({r: r, s: t.textContent});
    });
    for (var i = 0; i < boxes.length; i++)
      for (var j = i + 1; j < boxes.length; j++) {
        var a = boxes[i].r, b = boxes[j].r;
        var ox = Math.min(a.right, b.right) - Math.max(a.left, b.left), oy = Math.min(a.bottom, b.bottom) - Math.max(a.top, b.top);
        if (ox > 0.5 && oy > 0.5) {
          overlaps++;
          if (details.length < 20) details.push('overlap in svg ' + si + ': "' + boxes[i].s + '" / "' + boxes[j].s + '"');
        }
      }
  });
  put('svgs', svgs.length);
  put('svg_without_text', notext);
  put('overlaps', overlaps);
  // 7. no legend over the data: each legend's box against the plot's markers
  // and the segments of its lines, as rendered
  function segHits(x0, y0, x1, y1, r) {
    var t0 = 0, t1 = 1, dx = x1 - x0, dy = y1 - y0, p = [-dx, dx, -dy, dy], q = [x0 - r.left, r.right - x0, y0 - r.top, r.bottom - y0];
    for (var k = 0; k < 4; k++) {
      if (p[k] === 0) { if (q[k] < 0) return false; continue; }
      var t = q[k] / p[k];
      if (p[k] < 0) { if (t > t1) return false; if (t > t0) t0 = t; } else { if (t < t0) return false; if (t < t1) t1 = t; }
    }
    return true;
  }
  var legends = 0, covered = 0;
  svgs.forEach(function (s, si) {
    s.querySelectorAll('g.legend > rect').forEach(function (lr) {
      var b = lr.getBoundingClientRect();
      if (!(b.width > 0)) return;
      legends++;
      var r = {left: b.left + 0.5, right: b.right - 0.5, top: b.top + 0.5, bottom: b.bottom - 0.5}, n = 0;
      s.querySelectorAll('g.series circle, g.series line').forEach(function (c) {
        var cb = c.getBoundingClientRect();
        if (cb.right > r.left && cb.left < r.right && cb.bottom > r.top && cb.top < r.bottom) n++;
      });
      s.querySelectorAll('g.series polyline').forEach(function (pl) {
        var m = pl.getScreenCTM(), pts = pl.points, prev = null;
        for (var i = 0; i < pts.length; i++) {
          var x = m.a * pts[i].x + m.c * pts[i].y + m.e, y = m.b * pts[i].x + m.d * pts[i].y + m.f;
          if (prev ? segHits(prev[0], prev[1], x, y, r) : (x > r.left && x < r.right && y > r.top && y < r.bottom)) n++;
          prev = [x, y];
        }
      });
      covered += n;
      if (n && details.length < 20) details.push('legend over ' + n + ' data marks in svg ' + si + ' (' + (s.querySelector('text') || {}).textContent + ')');
    });
  });
  put('legends', legends);
  put('legend_over_data', covered);
  // 8. the smallest text in the figures, in px as rendered (font size times the SVG's scale)
  var minpx = Infinity, small = 0;
  svgs.forEach(function (s, si) {
    s.querySelectorAll('text').forEach(function (t) {
      var b = t.getBoundingClientRect(), m = t.getScreenCTM();
      if (!(b.width > 0) || !m) return;
      var px = parseFloat(getComputedStyle(t).fontSize) * Math.sqrt(Math.abs(m.a * m.d - m.b * m.c));
      if (px < minpx) minpx = px;
      if (px < 10 - 1e-6) { small++; if (details.length < 20) details.push('text ' + px.toFixed(1) + ' px in svg ' + si + ': "' + t.textContent + '"'); }
    });
  });
  put('min_svg_font_px', isFinite(minpx) ? minpx.toFixed(2) : -1);
  put('svg_text_under_10px', small);
  // 9. precision: in every "value ± SE" the SE has 1 or 2 significant digits
  // and the value ends at the same decimal place
  var pm = 0, pmbad = 0;
  function decimals(s) { var d = s.indexOf('.'); return d < 0 ? 0 : s.length - d - 1; }
  all.split('\n').forEach(function (t) {
    var m;
    PM.lastIndex = 0;
    while ((m = PM.exec(t))) {
      pm++;
      // (an integer's trailing zeros hold the place: "1300" is 1.3e3, two digits)
      var se = m[2].indexOf('.') < 0 ? m[2].replace(/0+$/, '') : m[2];
      var sd = se.replace('.', '').replace(/^0+/, '').length;
      if (decimals(m[1]) !== decimals(m[2]) || sd < 1 || sd > 2) {
        pmbad++;
        if (details.length < 20) details.push('precision: "' + m[0] + '" in "' + t.slice(0, 80) + '"');
      }
    }
  });
  put('value_se', pm);
  put('precision_violations', pmbad);
  // 5. where the findings are (page coordinates of the first matching element)
  function top(text) {
    var es = document.querySelectorAll('p, td, th, h2');
    for (var i = 0; i < es.length; i++)
      if (es[i].textContent.indexOf(text) >= 0) return Math.round(es[i].getBoundingClientRect().top + window.scrollY);
    return -1;
  }
  put('top_discovery', top('Discovery:'));
  put('top_heldout', top('held-out error'));
  put('top_coefficients', top('Fitted base model'));
  put('window_height', window.innerHeight);
  // 6. sections: how many blocks each holds
  document.querySelectorAll('h2').forEach(function (h) {
    var n = 0;
    for (var e = h.nextElementSibling; e && e.nodeName !== 'H2' && e.nodeName !== 'SCRIPT'; e = e.nextElementSibling) n++;
    put('section', n + ' ' + h.textContent);
  });
  details.forEach(function (d) { put('detail', d.replace(/\n/g, ' ')); });
  var pre = document.createElement('pre');
  pre.id = 'tb-verdict';
  pre.textContent = '\n' + out.join('\n') + '\nend\n';
  document.body.appendChild(pre);
})();
