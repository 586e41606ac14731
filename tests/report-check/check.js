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
  // 2. no number in prose with more than 4 significant digits
  var sig = 0, re = /(^|[^\w.\-])(-?\d+(\.\d+)?)(?![\w.])/g;
  prose.forEach(function (t) {
    var m;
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
