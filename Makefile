# Two commands do all the set-up on a fresh machine:
#   make          regenerate every figure and table (PROFILE=paper: the shipped agents and the
#                 committed stability rows; PROFILE=quick is faster), then the paper when TeX
#                 is installed
#   make retrain  the same from scratch: train every agent and run the stability sweep here
#   make test     lint, format check and the test suite (what CI runs; as root it installs
#                 TeX Live, poppler and Chromium from Debian first)
# More: make paper, make book, make book-student, make book-check, make lab.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
PROFILE ?= paper
SEED ?= 0

.PHONY: all reproduce retrain test lint bench venv clean paper paper-check book book-student book-check lab \
	tex-tools browser-tools

# Debian packages: TeX Live for the paper, poppler for its checks, Chromium for the book's
APT_NEED := scripts/apt-need.sh
TEX_NEED := latexmk=latexmk pdflatex=texlive-latex-base pdftotext=poppler-utils \
	-- texlive-latex-recommended texlive-fonts-recommended
BROWSER_NEED := chromium=chromium

# the paper is built from the paper profile's figures/ only (quick and smoke write build/PROFILE/)
all: reproduce
	@if [ "$(PROFILE)" != paper ] && [ "$(PROFILE)" != paper-retrain ]; then \
	echo "paper skipped: PROFILE=$(PROFILE) writes build/$(PROFILE)/, the paper comes from PROFILE=paper"; \
	elif command -v latexmk >/dev/null 2>&1; then $(MAKE) --no-print-directory paper; \
	else echo "paper skipped: no TeX Live (make paper installs it as root)"; fi

$(BIN)/activate:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

# torch first, from its CPU build, so that the project's torch range is already met
$(VENV)/.installed: pyproject.toml | $(BIN)/activate
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e ".[all]"
	touch $@

venv: $(VENV)/.installed

reproduce: venv
	$(BIN)/pdgc reproduce --profile $(PROFILE) --seed $(SEED)

# from scratch: every agent trained here, the profile's stability sweep run here
retrain: venv
	$(BIN)/pdgc reproduce --profile paper-retrain --seed $(SEED)
	@if command -v latexmk >/dev/null 2>&1; then $(MAKE) --no-print-directory paper; \
	else echo "paper skipped: no TeX Live (make paper installs it as root)"; fi

lint: venv
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: lint tex-tools browser-tools
	$(BIN)/python -m pytest

tex-tools:
	@$(APT_NEED) "make paper" $(TEX_NEED)

browser-tools:
	@$(APT_NEED) "the book's browser test" $(BROWSER_NEED)

# the manuscript from figures/ and paper/generated/results.tex (written by the notebooks)
# (PAPER_FLAGS, e.g. "--figures /tmp/f --build /tmp/b --out /tmp/pdgc.pdf": another run's outputs)
paper: venv tex-tools
	$(BIN)/pdgc paper build $(PAPER_FLAGS)

paper-check: venv
	$(BIN)/pdgc paper check $(PAPER_FLAGS)

# the course book from the executed notebooks of PROFILE (run first unless there: paper into
# build/ and figures/, smoke or quick into build/PROFILE/), e.g. make book PROFILE=smoke
# (BOOK_FLAGS, e.g. "--notebooks /tmp/b/notebooks --out /tmp/book")
book: venv
	$(BIN)/pdgc book build --profile $(PROFILE) $(BOOK_FLAGS)

book-student: venv
	$(BIN)/pdgc book build --student --profile $(PROFILE) $(BOOK_FLAGS)

# headless Chromium opens every chapter; screenshots in build/book-screenshots/
book-check: venv browser-tools
	$(BIN)/pdgc book check $(BOOK_FLAGS)

# JupyterLab at the project folder (jupytext pairs and opens the notebooks), the pdgc kernel
# (LAB_FLAGS, e.g. "--port 8888 --no-browser --ip 0.0.0.0"; "-- OPTION" for jupyter lab itself)
lab: venv
	$(BIN)/pdgc lab $(LAB_FLAGS)

bench: venv
	$(BIN)/pdgc bench

clean:
	rm -rf build .pytest_cache
